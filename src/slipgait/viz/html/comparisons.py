"""Figures and tables of ``slipgait compare`` (SLIP synchronization vs Kajita's method) and of
``slipgait validate`` (the gait replayed in MuJoCo).

Compare: both methods' hops over the percentage of each one's own cycle (paper Figs. 9-11 and
the vertical ground force), SLIP method solid, Kajita's dashed.  Validate: per hop, the drift of
the touchdown state, the touchdown time against the plan, the contact-force error and the foot
speed at touchdown.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from slipgait.viz.html.plots import (
    COLORS,
    ArrayStore,
    Figure,
    Rows,
    axis,
    axis_names,
    base_layout,
    grid_domains,
    line,
    panel_title,
    rows_for,
)

__all__ = ["compare_figures", "compare_tables", "validation_figures", "validation_table"]

_PCT = "percentage of the method's cycle (%)"
_METHODS = (
    ("meghdari", "SLIP synchronization", "solid"),
    ("kajita", "Kajita (reconstructed)", "dash"),
)


def _percent(traj) -> np.ndarray:
    t = np.asarray(traj["t"], float)
    span = t[-1] - t[0]
    return 100.0 * (t - t[0]) / span if span > 0 else np.zeros_like(t)


def compare_figures(
    trajectories: Mapping[str, Mapping[str, np.ndarray]], store: ArrayStore
) -> tuple[list[Figure], list[Rows]]:
    """Figs. 9-11 and the ground forces of both methods; ``trajectories`` maps ``meghdari`` and
    ``kajita`` to their trajectory columns."""
    series = {}
    rows_used = []
    for key, _, _ in _METHODS:
        traj = trajectories.get(key)
        if traj is None:
            continue
        rows = rows_for(traj, 1500)
        rows_used.append(rows)
        series[key] = (traj, rows, store.add(f"cmp.{key}.pct", rows.take(_percent(traj))))
    if not series:
        return [], rows_used
    figs = []

    def ref(key, name):
        traj, rows, _ = series[key]
        return store.add(f"cmp.{key}.{name}", rows.take(traj[name]))

    # Fig. 9: CoM trajectory
    data = []
    for key, label, dash in _METHODS:
        if key in series:
            traj, rows, _ = series[key]
            data.append(
                line(
                    ref(key, "com_x"),
                    ref(key, "com_y"),
                    label,
                    COLORS[key],
                    dash,
                    hovertemplate="x %{x:.4g}, y %{y:.4g}",
                )
            )
    figs.append(
        Figure(
            "fig-cmp-com",
            "CoM trajectory of both methods (paper Fig. 9)",
            "The CoM's path over one hop (stance, then flight), equal scales.",
            data,
            base_layout(
                xaxis=axis("CoM x (m)"),
                yaxis=axis("CoM y (m)", scaleanchor="x", scaleratio=1),
                hovermode="closest",
            ),
        )
    )
    n = 0
    first = next(iter(series.values()))[0]
    while f"theta{n + 1}" in first:
        n += 1
    data = []
    for key, label, dash in _METHODS:
        if key in series:
            pct = series[key][2]
            for i in range(n):
                data.append(
                    line(
                        pct,
                        ref(key, f"theta{i + 1}"),
                        f"θ{i + 1} {label}",
                        COLORS["links"][i % 5],
                        dash,
                    )
                )
    figs.append(
        Figure(
            "fig-cmp-angles",
            "Joint angles of both methods (paper Fig. 10)",
            "Absolute link angles over each method's cycle; SLIP synchronization solid, "
            "Kajita's dashed.",
            data,
            base_layout(xaxis=axis(_PCT), yaxis=axis("angle (rad)")),
        )
    )
    joints = []
    for traj, _, _ in series.values():
        for name in traj:
            if name.startswith("tau_") and name not in joints:
                joints.append(name)
    order = {"tau_ankle": 0, "tau_knee": 1, "tau_hip": 2}  # from the foot up, as in Fig. 11
    joints.sort(key=lambda j: order.get(j, 3))
    doms = grid_domains(len(joints), 1, ygap=0.1)
    data, layout = [], base_layout(annotations=[])
    for k, name in enumerate(joints):
        xa, ya, xkey, ykey = axis_names(k)
        (x0, x1), (y0, y1) = doms[k]
        layout[xkey] = axis(
            _PCT if k == len(joints) - 1 else "",
            domain=[x0, x1],
            anchor=ya,
            **({} if k == 0 else {"matches": "x"}),
        )
        layout[ykey] = axis(f"{name.removeprefix('tau_')} (N m)", domain=[y0, y1], anchor=xa)
        for key, label, dash in _METHODS:
            if key in series and name in series[key][0]:
                data.append(
                    line(
                        series[key][2],
                        ref(key, name),
                        label,
                        COLORS[key],
                        dash,
                        xaxis=xa,
                        yaxis=ya,
                        showlegend=k == 0,
                    )
                )
    figs.append(
        Figure(
            "fig-cmp-torques",
            "Joint torques of both methods (paper Fig. 11)",
            "Ankle, knee and hip torques (N m) over each method's cycle. The SLIP method has no "
            "ankle motor (its ankle torque is zero); Kajita's pattern needs one.",
            data,
            layout,
            height=170 * len(joints) + 90,
        )
    )
    data = []
    for key, label, dash in _METHODS:
        if key in series:
            data.append(line(series[key][2], ref(key, "grf_y"), label, COLORS[key], dash))
    figs.append(
        Figure(
            "fig-cmp-grf",
            "Vertical ground force of both methods",
            "F_y over each method's cycle: the SLIP's k (r0 − r) and Kajita's prescribed profile.",
            data,
            base_layout(xaxis=axis(_PCT), yaxis=axis("F_y (N)")),
        )
    )
    return figs, rows_used


def _val(x, fmt="{:.3g}", unit="") -> str:
    if x is None:
        return "–"
    if isinstance(x, (list, tuple)):
        return " .. ".join(fmt.format(v) for v in x) + (f" {unit}" if unit else "")
    if isinstance(x, bool):
        return "yes" if x else "no"
    return fmt.format(x) + (f" {unit}" if unit else "")


def compare_tables(record: Mapping) -> tuple[list[tuple[str, str, str]], list[dict]]:
    """(method rows: quantity, SLIP method, Kajita; the paper's claims with their verdicts)."""
    m = record["methods"]["meghdari"]
    k = record["methods"]["kajita"]
    rows = [
        (
            "step length",
            _val(m["step_length_m"] * 100, unit="cm"),
            _val(k["step_length_m"] * 100, unit="cm"),
        ),
        (
            "forward speed",
            _val(m["forward_speed_m_s"], unit="m/s"),
            _val(k["forward_speed_m_s"], unit="m/s"),
        ),
        (
            "cycle / stance time",
            f"{m['cycle_time_s']:.4g} / {m['stance_time_s']:.4g} s",
            f"{k['cycle_time_s']:.4g} / {k['stance_time_s']:.4g} s",
        ),
        ("stance fraction", _val(m["stance_fraction"]), _val(k["stance_fraction"])),
    ]
    for joint in m.get("torques", {}):
        tm, tk = m["torques"][joint], k["torques"].get(joint, {})
        rows.append(
            (
                f"{joint} torque: range, RMS",
                f"{_val(tm['range_Nm'])} N m, {tm['rms_Nm']:.3g}",
                f"{_val(tk.get('range_Nm'))} N m, {_val(tk.get('rms_Nm'))}",
            )
        )
    rows += [
        (
            "positive work per hop",
            _val(m["positive_work_J"], unit="J"),
            _val(k["positive_work_J"], unit="J"),
        ),
        (
            "peak vertical ground force",
            _val(m["peak_grf_y_N"], unit="N"),
            _val(k["peak_grf_y_N"], unit="N"),
        ),
        (
            "F_y jump at touchdown / takeoff",
            f"{m['grf_y_jump_touchdown_N']:.2g} / {m['grf_y_jump_takeoff_N']:.2g} N",
            f"{k['grf_y_jump_touchdown_N']:.2g} / {k['grf_y_jump_takeoff_N']:.2g} N",
        ),
        (
            "foot speed at touchdown",
            _val(m["foot_speed_at_touchdown_m_s"], "{:.2g}", "m/s"),
            _val(k["foot_speed_at_touchdown_m_s"], "{:.2g}", "m/s"),
        ),
        (
            "change of the angular momentum about the CoM over stance",
            _val(m["angular_momentum_change_in_stance"], "{:.2g}", "kg m²/s"),
            _val(k["angular_momentum_change_in_stance"], "{:.2g}", "kg m²/s"),
        ),
    ]
    wm, wk = m.get("wall_time_s", {}), k.get("wall_time_s", {})
    if "generate_median" in wm and "generate_median" in wk:
        rows.append(
            (
                "one hop generated (median wall time)",
                _val(wm["generate_median"], unit="s"),
                _val(wk["generate_median"], unit="s"),
            )
        )
    return rows, list(record.get("paper_claims", []))


def validation_figures(record: Mapping, store: ArrayStore) -> list[Figure]:
    """Per-hop drift, touchdown timing, contact-force error and foot speed of the MuJoCo
    replay; for the closed loop (``controller = closed-loop``), the touchdown state's deviation
    from the gait, the touchdown minus the plan's end, and the speed."""
    panels = []
    for key, title, scale, extra in (
        (
            "touchdown_deviation",
            "touchdown state off the gait (2-norm, rad and rad/s)",
            1.0,
            {"type": "log", "exponentformat": "power"},
        ),
        ("touchdown_time_error_s", "touchdown minus the plan's end (ms)", 1e3, {}),
        ("speed_m_s", "speed, step over cycle (m/s)", 1.0, {}),
        (
            "touchdown_drift_per_hop",
            "touchdown state drift (2-norm, rad and rad/s)",
            1.0,
            {"type": "log", "exponentformat": "power"},
        ),
        ("touchdown_time_minus_plan_s", "touchdown time minus plan (ms)", 1e3, {}),
        ("contact_force_rms_error_per_hop_N", "contact force vs ours, RMS per stance (N)", 1.0, {}),
        (
            "touchdown_foot_speed_m_s",
            "foot speed at touchdown (m/s)",
            1.0,
            {"type": "log", "exponentformat": "power"},
        ),
    ):
        values = record.get(key)
        if values:
            panels.append((title, np.asarray(values, float) * scale, extra))
    if not panels:
        return []
    doms = grid_domains(len(panels), 2)
    data, layout = [], base_layout(annotations=[], hovermode="closest", showlegend=False)
    for k, (title, values, extra) in enumerate(panels):
        xa, ya, xkey, ykey = axis_names(k)
        (x0, x1), (y0, y1) = doms[k]
        hops = np.arange(1, values.size + 1)
        layout[xkey] = axis(
            "hop" if k >= len(panels) - 2 else "", domain=[x0, x1], anchor=ya, dtick=1
        )
        layout[ykey] = axis("", domain=[y0, y1], anchor=xa, **extra)
        layout["annotations"].append(panel_title(k, title))
        data.append(
            {
                "type": "scatter",
                "mode": "lines+markers",
                "x": store.add(f"val.hop{k}", hops),
                "y": store.add(f"val.{k}", values),
                "xaxis": xa,
                "yaxis": ya,
                "name": title,
                "line": {"color": COLORS["biped"]},
                "hovertemplate": "hop %{x}: %{y:.3g}<extra></extra>",
            }
        )
    return [
        Figure(
            "fig-validation",
            "The gait on MuJoCo's own contact, hop by hop",
            f"{record.get('hops_completed', '?')} of {record.get('hops_requested', '?')} hops "
            "completed; the foot is free and MuJoCo decides when it lands and lifts.",
            data,
            layout,
            height=520,
        )
    ]


def validation_table(record: Mapping) -> list[tuple[str, str]]:
    """Key numbers of ``validation.json`` as (quantity, value) rows."""
    rows = []
    for key, label, fmt, unit in (
        ("engine", "engine", "{}", ""),
        ("mujoco_version", "MuJoCo version", "{}", ""),
        (
            "stance_com_max_deviation_m",
            "stance replay (foot pinned): CoM vs SLIP, max",
            "{:.2g}",
            "m",
        ),
        (
            "stance_joint_angle_max_deviation_rad",
            "stance replay: joint angles, max",
            "{:.2g}",
            "rad",
        ),
        ("hops_completed", "hops completed on MuJoCo's contact", "{}", ""),
        ("hops_requested", "hops requested", "{}", ""),
        ("failure", "failure", "{}", ""),
        ("touchdown_drift_growth_per_hop", "growth of the touchdown drift per hop", "{:.3g}", ""),
        ("contact_force_rms_error_N", "contact force vs ours, RMS over all hops", "{:.3g}", "N"),
        ("contact_force_max_error_N", "contact force vs ours, max", "{:.3g}", "N"),
        ("controller", "controller", "{}", ""),
        ("stabilizer", "hop-to-hop feedback", "{}", ""),
        ("stance_com_vs_slip_rms_m", "stance CoM vs the controller's SLIP, RMS", "{:.2g}", "m"),
        ("stance_com_vs_slip_max_m", "stance CoM vs the controller's SLIP, max", "{:.2g}", "m"),
        (
            "ground_force_vs_slip_rms_relative",
            "ground force vs SLIP spring force, RMS over peak",
            "{:.3g}",
            "",
        ),
        ("real_time_factor", "real-time factor", "{:.3g}", ""),
    ):
        if key in record:
            v = record[key]
            rows.append((label, "none" if v is None else _val(v, fmt, unit)))
    return rows
