"""Progress for the long steps: a tqdm bar on a terminal, plain lines elsewhere (SLURM,
nohup, CI logs), at most one line per tenth of the work."""

from __future__ import annotations

import sys
import time


class Progress:
    def __init__(self, total: int, desc: str, unit: str = "it", initial: int = 0):
        self.total, self.desc, self.unit = total, desc, unit
        self.n = initial
        self._bar = None
        self._next_line = 0
        self._start = time.perf_counter()
        if sys.stderr.isatty():
            try:
                from tqdm import tqdm

                self._bar = tqdm(total=total, desc=desc, unit=unit, initial=initial, leave=False)
            except ImportError:
                self._bar = None
        self._step = max(1, total // 10)
        self._next_line = initial - initial % self._step + self._step

    def update(self, k: int = 1, **postfix) -> None:
        self.n += k
        if self._bar is not None:
            self._bar.update(k)
            if postfix:
                self._bar.set_postfix(postfix, refresh=False)
        elif self.n >= self._next_line or self.n == self.total:
            self._next_line += self._step
            extra = "".join(f" {key}={value}" for key, value in postfix.items())
            elapsed = time.perf_counter() - self._start
            print(f"{self.desc}: {self.n}/{self.total} {self.unit} ({elapsed:.0f} s){extra}",
                  file=sys.stderr, flush=True)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
