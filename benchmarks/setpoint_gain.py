"""How the `both` setpoint loop's integral gain (envs/hvac.py `SETPOINT_GAIN_BOTH_PER_KH`) was
chosen, on each district's train period only, batteries idle, for a grid of gains: the share of
house-hours out of band and the discomfort per house with every setpoint held at the band's
middle, and under uniform random setpoints redrawn per house and hour (seeded; the exploration a
learner starts from, by which the one-side loop's gain was chosen).

    python benchmarks/setpoint_gain.py --districts california25 california25_summer

A larger gain follows the mild climate's day-night swing (heat at night, cooling by day)
faster; too large a one sets CityLearn's LSTM houses into an hour-to-hour cycle.
"""

from __future__ import annotations

import argparse

import numpy as np

from coordbench.envs import hvac, parallel_env
from coordbench.metrics import band_bounds

SMALLEST = "--districts california3 --gains 0.04 0.1"


def comfort(district: str, gain: float, period: str = "train", random_seed: int | None = None) -> tuple[float, float]:
    """(% of house-hours out of band, K.h per house) with every setpoint at the band's middle, or
    uniform random setpoints from `random_seed`."""
    default = hvac.SETPOINT_GAIN_BOTH_PER_KH
    hvac.SETPOINT_GAIN_BOTH_PER_KH = gain  # the loop reads it every hour
    try:
        env = parallel_env(district=district, period=period, hvac_action="setpoint")
        if env.hvac_mode != "both":
            raise SystemExit(f"{district} is a {env.hvac_mode} district; this loop is the `both` one")
        lo, hi = band_bounds(env.house_bands)
        env.reset()
        rng = None if random_seed is None else np.random.default_rng(random_seed)
        out, kh = [], []
        while env.agents:
            x = np.zeros(env.n_buildings) if rng is None else rng.uniform(-1.0, 1.0, env.n_buildings)
            _, _, _, _, info = env.step({a: np.array([x[i], 0.0], np.float32) for i, a in enumerate(env.building_agents)})
            t = np.array([info[a]["indoor_temp_c"] for a in env.building_agents], dtype=float)
            v = np.maximum(lo - t, 0.0) + np.maximum(t - hi, 0.0)
            out.append(v > 0)
            kh.append(v)
        env.close()
    finally:
        hvac.SETPOINT_GAIN_BOTH_PER_KH = default
    return 100.0 * float(np.mean(out)), float(np.sum(kh)) / env.n_buildings


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--districts", nargs="+", default=["california25", "california25_summer"])
    p.add_argument("--gains", nargs="+", type=float, default=[0.04, 0.07, 0.1, 0.15, 0.2])
    p.add_argument("--period", default="train")
    args = p.parse_args()
    print(f"| district ({args.period}) | gain 1/(K h) | middle: exceedance % | middle: K.h per house "
          "| random: exceedance % | random: K.h per house |")
    print("|---|---|---|---|---|---|")
    for district in args.districts:
        for gain in args.gains:
            middle, random = comfort(district, gain, args.period), comfort(district, gain, args.period, random_seed=0)
            mark = " (default)" if gain == hvac.SETPOINT_GAIN_BOTH_PER_KH else ""
            print(f"| {district} | {gain:g}{mark} | {middle[0]:.1f} | {middle[1]:.1f} | {random[0]:.1f} | {random[1]:.1f} |",
                  flush=True)


if __name__ == "__main__":
    main()
