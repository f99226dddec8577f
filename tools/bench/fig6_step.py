"""docs/targets.md figure 6: wheel-speed step 0 -> 10 rad/s on both wheels with CMD_WHEELS,
default robot, acceleration limits off; and docs/step-response.png.

A deterministic `--replay` log at `--speed 0`: PARAM WRITE max_linear_accel 0,
max_angular_accel 0 (no limit) and odom_period 1 ms (a --log row every 1 ms), ENABLE,
CMD_WHEELS 0/0 until the step at t = 0.5 s, then CMD_WHEELS 10/10 every 20 ms.
From the --log truth columns left_speed/right_speed (the plant's wheel speeds):
10-90 % rise time (linear interpolation between 1 ms rows), overshoot (peak over
10 rad/s after the step), and mean |error| over 0.5-1.0 s after the step; each the
worse of the two wheels. The replay is deterministic, so one run is the figure.
"""
from __future__ import annotations

from pathlib import Path

from common import ROOT, SIM, Ctx, Row, crossing, read_csv, run, wheel_step_log

STEP_T = 0.5
END_T = 1.6
TARGET_RAD_S = 10.0
PNG = ROOT / "docs" / "step-response.png"


def make_log(ctx: Ctx) -> Path:
    return wheel_step_log(TARGET_RAD_S, STEP_T, END_T).write(ctx.path("step.log"))


def analyse(c: dict[str, list[float]]) -> dict[str, dict[str, float]]:
    t = c["t"]
    i0 = next(i for i, x in enumerate(t) if x >= STEP_T - 1e-9)
    out = {}
    for side in ("left", "right"):
        y = c[f"{side}_speed"]
        t10 = crossing(t, y, 0.1 * TARGET_RAD_S, i0)
        t90 = crossing(t, y, 0.9 * TARGET_RAD_S, i0)
        peak = max(y[i0:])
        win = [abs(v - TARGET_RAD_S) for x, v in zip(t, y) if STEP_T + 0.5 <= x <= STEP_T + 1.0 + 1e-9]
        signed = [v - TARGET_RAD_S for x, v in zip(t, y) if STEP_T + 0.5 <= x <= STEP_T + 1.0 + 1e-9]
        out[side] = {
            "rise_s": (t90 - t10) if t10 is not None and t90 is not None else float("inf"),
            "t10": t10 or float("nan"), "t90": t90 or float("nan"),
            "overshoot": max(0.0, (peak - TARGET_RAD_S) / TARGET_RAD_S),
            "mean_abs_err": sum(win) / len(win) / TARGET_RAD_S,
            "mean_err": sum(signed) / len(signed) / TARGET_RAD_S,
            "peak_current": max(abs(a) for a in c[f"{side}_current"][i0:]),
            "ripple_pp": max(signed) - min(signed),
            "volt_pp": (max(v for x, v in zip(t, c[f"{side}_voltage"]) if STEP_T + 0.5 <= x <= STEP_T + 1.0)
                        - min(v for x, v in zip(t, c[f"{side}_voltage"]) if STEP_T + 0.5 <= x <= STEP_T + 1.0)),
        }
    return out


def plot(c: dict[str, list[float]], res: dict[str, dict[str, float]], png: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t_ms = [(x - STEP_T) * 1000.0 for x in c["t"]]
    keep = [i for i, x in enumerate(t_ms) if -50.0 <= x <= 1000.0]
    tt = [t_ms[i] for i in keep]

    def col(name: str) -> list[float]:
        return [c[name][i] for i in keep]

    fig, ax = plt.subplots(3, 1, figsize=(8, 8.4), dpi=100, sharex=True,
                           gridspec_kw={"height_ratios": [2.2, 1.3, 1.3]})
    a = ax[0]
    a.axhline(TARGET_RAD_S, color="0.6", lw=1, ls="--", label="target 10 rad/s")
    a.axhspan(0.99 * TARGET_RAD_S, 1.01 * TARGET_RAD_S, color="0.85", lw=0, label="±1 %")
    a.plot(tt, col("left_speed"), color="tab:blue", lw=1.8, label="left, plant (truth)")
    a.plot(tt, col("right_speed"), color="tab:orange", lw=1.2, ls="--", label="right, plant (truth)")
    a.plot(tt, col("est_left_speed"), color="tab:green", lw=1.0, label="left, firmware estimate")
    a.plot(tt, col("est_right_speed"), color="tab:red", lw=0.8, ls=":", label="right, firmware estimate")
    L = res["left"]
    for x in (L["t10"], L["t90"]):
        a.axvline((x - STEP_T) * 1000.0, color="0.4", lw=0.8, ls=":")
    a.set_ylabel("wheel speed (rad/s)")
    a.set_title(f"CMD_WHEELS step 0 → 10 rad/s, default robot, accel limits off\n"
                f"rise 10–90 % {L['rise_s'] * 1e3:.1f} ms, overshoot {L['overshoot'] * 100:.2f} %, "
                f"mean |error| 0.5–1.0 s {L['mean_abs_err'] * 100:.2f} % (left)", fontsize=11)
    a.legend(loc="lower right", fontsize=8, ncol=2)
    a.grid(alpha=0.3)
    # the rise, zoomed
    ins = a.inset_axes((0.21, 0.13, 0.31, 0.52))
    z = [i for i, x in enumerate(tt) if -10.0 <= x <= 130.0]
    ins.plot([tt[i] for i in z], [col("left_speed")[i] for i in z], color="tab:blue", lw=1.6)
    ins.plot([tt[i] for i in z], [col("est_left_speed")[i] for i in z], color="tab:green", lw=1.0)
    for lev in (0.1, 0.9):
        ins.axhline(lev * TARGET_RAD_S, color="0.6", lw=0.8, ls=":")
    for x in (L["t10"], L["t90"]):
        ins.axvline((x - STEP_T) * 1000.0, color="0.4", lw=0.8, ls=":")
    ins.set_title("first 130 ms (left): 10 % and 90 % marked", fontsize=8)
    ins.tick_params(labelsize=7)
    ins.set_xlabel("ms", fontsize=7, labelpad=1)
    ins.set_ylabel("rad/s", fontsize=7, labelpad=1)
    ins.grid(alpha=0.3)

    a = ax[1]
    a.plot(tt, col("left_voltage"), color="tab:blue", lw=1.6, label="left, applied (duty × battery)")
    a.plot(tt, col("right_voltage"), color="tab:orange", lw=1.0, ls="--", label="right, applied")
    a.plot(tt, col("cmd_left_voltage"), color="tab:green", lw=0.9, ls=":", label="left, firmware command")
    a.plot(tt, col("battery_voltage"), color="0.5", lw=1, label="battery")
    a.set_ylabel("voltage (V)")
    a.set_ylim(-0.5, 13.0)
    a.legend(loc="center right", fontsize=8, ncol=2)
    a.grid(alpha=0.3)

    a = ax[2]
    a.plot(tt, col("left_current"), color="tab:blue", lw=1.6, label="left")
    a.plot(tt, col("right_current"), color="tab:orange", lw=1.0, ls="--", label="right")
    a.axhline(4.0, color="tab:red", lw=1, ls="--", label="current_limit 4 A")
    a.set_ylabel("motor current (A)")
    a.set_xlabel("time after the step (ms)")
    a.legend(loc="center right", fontsize=8)
    a.grid(alpha=0.3)
    fig.tight_layout()
    png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(png)
    plt.close(fig)


def measure(ctx: Ctx, png: Path = PNG) -> list[Row]:
    log = make_log(ctx)
    csvp = ctx.path("step.csv")
    argv = [SIM, "--replay", log, "--speed", "0", "--duration", f"{END_T:g}", "--log", csvp]
    run(argv)
    c = read_csv(csvp)
    res = analyse(c)
    plot(c, res, png)
    worst = {k: max(res[s][k] for s in res) for k in ("rise_s", "overshoot", "mean_abs_err")}
    signed = max((res[s]["mean_err"] for s in res), key=abs)
    base = ("`ddrive-sim --replay step.log --speed 0 --duration 1.6 --log step.csv`; step.log: PARAM WRITE "
            "max_linear_accel 0, max_angular_accel 0, odom_period 1, ENABLE, CMD_WHEELS 10/10 from t = 0.5 s "
            "every 20 ms; truth columns left/right_speed, 1 ms rows; worse wheel; deterministic, 1 run")
    L = res["left"]
    return [
        Row("6 wheel step 0→10 rad/s: 10–90 % rise", f"{worst['rise_s'] * 1e3:.1f} ms",
            "<= 75 ms (4 A limit allows ~58 ms)", worst["rise_s"] <= 0.075,
            base + f"; 10 % at +{(L['t10'] - STEP_T) * 1e3:.1f} ms, 90 % at +{(L['t90'] - STEP_T) * 1e3:.1f} ms; "
            f"peak current {max(res[s]['peak_current'] for s in res):.2f} A"),
        Row("6 wheel step: overshoot", f"{worst['overshoot'] * 100:.2f} %", "<= 5 %", worst["overshoot"] <= 0.05,
            "peak of the truth speed after the step over 10 rad/s; same run"),
        Row("6 wheel step: mean error 0.5–1.0 s after", f"{worst['mean_abs_err'] * 100:.3f} %", "<= 1 %",
            worst["mean_abs_err"] <= 0.01,
            f"mean |speed − 10| / 10 over the 501 rows from +0.5 s to +1.0 s (signed mean {signed * 100:+.3f} %); "
            f"same run; steady-state ripple {L['ripple_pp']:.2f} rad/s, {L['volt_pp']:.2f} V peak-to-peak "
            f"(left); plot docs/step-response.png"),
    ]


if __name__ == "__main__":
    import sys
    import tempfile

    with tempfile.TemporaryDirectory() as d:
        png = Path(sys.argv[1]) if len(sys.argv) > 1 else PNG
        for r in measure(Ctx(Path(d)), png):
            print(f"{r.figure}: {r.value} (target {r.target}) {r.verdict}\n    {r.how}")
