"""``python -m service``: serve with the settings' host, port and workers (see :mod:`service.launcher`)."""

from .launcher import main

if __name__ == "__main__":
    main()
