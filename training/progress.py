"""What a training run shows while it runs: a live panel on a terminal, one line per iteration
otherwise (a log file under ``nohup`` stays greppable)."""

from __future__ import annotations

from rich.console import Console, Group
from rich.live import Live
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn
from rich.table import Table

# (stats key, label, format) in display order; keys missing from an iteration's stats are skipped.
FIELDS = (
    ("samples", "samples", "{:,}"),
    ("samples_per_s", "samples/s", "{:,.0f}"),
    ("mean_reward", "mean reward", "{:.4f}"),
    ("episode_length", "episode length", "{:.1f}"),
    ("failure_rate", "failure rate", "{:.3f}"),
    ("value_loss", "value loss", "{:.4g}"),
    ("approx_kl", "approx KL", "{:.4f}"),
    ("clip_fraction", "clip fraction", "{:.3f}"),
    ("policy_lr", "policy rate", "{:.2e}"),
)
LINE_KEYS = ("iteration", "samples", "samples_per_s", "mean_reward", "episode_length", "failure_rate", "value_loss", "approx_kl")


def stats_line(stats: dict) -> str:
    """``key=value`` for the iteration's main numbers (the log-file format)."""
    return "  ".join(f"{k}={stats[k]:.4g}" if isinstance(stats[k], float) else f"{k}={stats[k]}" for k in LINE_KEYS if k in stats)


class TrainingDisplay:
    """``update(stats)`` after each iteration (and warm-start epoch); use as a context manager.

    ``live=None`` picks the panel when the console is a terminal.
    """

    def __init__(self, total: int, start: int = 0, console: Console | None = None, live: bool | None = None, title: str = "PPO"):
        self.console = console or Console()
        self.live = self.console.is_terminal if live is None else live
        self.title = title
        self.latest: dict = {}
        self.progress = Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
                                 TimeRemainingColumn(), console=self.console)
        self.task = self.progress.add_task(title, total=total, completed=start)
        self._live: Live | None = None

    def __enter__(self) -> "TrainingDisplay":
        if self.live:
            self._live = Live(self._render(), console=self.console, refresh_per_second=2)
            self._live.__enter__()
        return self

    def __exit__(self, *exc) -> None:
        if self._live is not None:
            self._live.__exit__(*exc)
            self._live = None

    def update(self, stats: dict) -> None:
        if "iteration" not in stats:  # a warm start's line (the gates' epochs, the critic's rounds)
            step = next((f"{k.replace('warmstart', 'warm start').replace('_', ' ')} {v}" for k, v in stats.items()
                         if k.endswith(("_epoch", "_round"))), "warm start")
            figures = " ".join(f"{k}={v:.4g}" for k, v in stats.items() if not k.endswith(("_epoch", "_round")))
            self.console.print(f"{step}: {figures}", highlight=False)
            return
        self.latest = stats
        self.progress.update(self.task, completed=stats["iteration"])
        if self._live is not None:
            self._live.update(self._render())
        else:
            self.console.print(stats_line(stats), highlight=False, soft_wrap=True)

    def table(self) -> Table:
        table = Table(show_header=False, show_edge=False, box=None, padding=(0, 2))
        table.add_column(style="dim")
        table.add_column(justify="right")
        for key, label, fmt in FIELDS:
            if key in self.latest:
                table.add_row(label, fmt.format(self.latest[key]))
        return table

    def _render(self) -> Group:
        return Group(self.progress.get_renderable(), self.table())
