"""A node whose shutdown takes a while (like a recorder finishing its bag), for the stop tests."""

from __future__ import annotations

import time

from hato import graph


class SlowClose(graph.Node):
    def __init__(self, **kwargs):
        super().__init__("slow_close", **kwargs)
        self.close_s = float(self.declare_parameter("close_s", 2.0).value)
        if self.declare_parameter("sigterm_in_exec", False).value:
            # SIGTERM while code built by exec() runs, as when a lazy import builds dataclasses
            exec("import os, signal, time\nos.kill(os.getpid(), signal.SIGTERM)\n"
                 "end = time.monotonic() + 30\nwhile time.monotonic() < end:\n    pass\n")
            raise RuntimeError("SIGTERM did not interrupt the constructor")
        self.timer = self.create_timer(0.01, self.first_tick)

    def first_tick(self) -> None:  # the executor is spinning: a SIGTERM now ends in close()
        self.timer.cancel()
        print("up", flush=True)

    def close(self) -> None:
        print("closing", flush=True)
        time.sleep(self.close_s)
        print("closed", flush=True)


def main(args=None):
    graph.run_node(SlowClose, args)


if __name__ == "__main__":
    main()
