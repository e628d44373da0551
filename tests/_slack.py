"""Wall-clock bounds in the suite: what a quiet machine needs, times :data:`SLACK`.

A few tests check that work is bounded in time: refused at once, stopped at its
deadline, /healthz answered while a solve runs.  Beside a process that kept both cores
busy, with the suite on two processes, such work took up to twice its quiet time (the
stream-flood attack: 18 s quiet, 32 s loaded).  SLACK allows twice that again, and what
these tests keep out still fails them: the findings they came from ran minutes past a
deadline, or held a slot for a whole batch.
"""

SLACK = 4.0
