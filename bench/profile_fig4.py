"""Profile the Fig. 4 co-simulation (pyinstrument) and print the top entries.

Run by hand: ``python bench/profile_fig4.py`` (needs ``pip install pyinstrument``).
"""

from __future__ import annotations

from pathlib import Path

from pyinstrument import Profiler

from wmr_cosim.scenario import load_scenario

ROOT = Path(__file__).resolve().parent.parent


def main() -> None:
    scenario = load_scenario(ROOT / "scenarios" / "paper_fig4.toml")
    with scenario.cosimulation(rebuild=False) as sim:
        profiler = Profiler(interval=0.001)
        profiler.start()
        sim.run()
        profiler.stop()
    print(profiler.output_text(unicode=False, color=False, show_all=False))


if __name__ == "__main__":
    main()
