"""``python -m service``: serve with the settings' host, port and workers (see :mod:`service.web.launcher`)."""

from .web.launcher import main

if __name__ == "__main__":
    main()
