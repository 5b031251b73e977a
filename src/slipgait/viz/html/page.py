"""Assembling ``report.html``: sections, tables, the embedded data, plotly.js and the player.

The page is one file: plotly.js (``viz/assets/plotly-basic.min.js``), the page's script and
style sheet are inlined once, the data goes into one ``<script type="application/json">``, and a
Content-Security-Policy with ``default-src 'none'`` forbids every fetch (a request that a
future change might add fails loudly, as a console error, instead of leaking).
"""

from __future__ import annotations

import html
import json
import math
from importlib import resources
from pathlib import Path

import numpy as np

from slipgait.analysis.report import hop_report_rows, method_checks
from slipgait.viz.html.comparisons import (
    compare_figures,
    compare_tables,
    validation_figures,
    validation_table,
)
from slipgait.viz.html.data import RunData, read_run
from slipgait.viz.html.families import (
    LIBRARY_COLUMNS,
    failed_rows,
    first_column,
    library_figures,
    sweep_figures,
)
from slipgait.viz.html.hop import animation_frames, hop_figures, stability_figures
from slipgait.viz.html.plots import COLORS, ArrayStore, Figure, rows_for

__all__ = ["render_report_html", "write_report_html", "json_for_script", "PLOTLY_VERSION"]

PLOTLY_VERSION = "4.2.0"
"""Version of the vendored plotly.js (``plotly.js-basic-dist-min``; viz/assets/README.md)."""

_CSP = (
    "default-src 'none'; script-src 'unsafe-inline'; style-src 'unsafe-inline'; "
    "img-src data: blob:; font-src 'none'; connect-src 'none'; base-uri 'none'; "
    "form-action 'none'"
)
_SIG = 6  # significant digits of the embedded numbers


def _asset(name: str) -> str:
    return resources.files("slipgait.viz").joinpath("assets", name).read_text(encoding="utf-8")


def _script_safe(text: str) -> str:
    """Script code (the vendored assets, not data) that cannot end its ``<script>`` element
    early."""
    return text.replace("</", "<\\/")


_JSON_IN_HTML = str.maketrans(
    {"<": "\\u003c", ">": "\\u003e", "&": "\\u0026", "\u2028": "\\u2028", "\u2029": "\\u2029"}
)


def json_for_script(text: str) -> str:
    """JSON text made safe to inline in a ``<script>`` element: every ``<``, ``>`` and ``&``
    becomes ``\\u003c``, ``\\u003e``, ``\\u0026`` (and U+2028/U+2029 their escapes).

    The one place where data enters the page's scripts (:func:`render_report_html`'s
    ``script#report-data``).  Escaping ``</`` alone was not enough: a string such as
    ``<!--<script>`` from a run's files puts the HTML parser into the script's "double
    escaped" state, where the element's own ``</script>`` no longer ends it, and the page drew
    none of its plots.  In JSON these characters can stand only inside strings, so the
    replacement is exact: ``JSON.parse`` (or ``json.loads``) gives back the original text.
    """
    return text.translate(_JSON_IN_HTML)


def _number(v: float) -> str:
    return f"{v:.{_SIG}g}" if math.isfinite(v) else "null"


def _json_payload(store: ArrayStore, figures: list[Figure], animation: dict | None) -> str:
    arrays = ",".join(
        f"{json.dumps(k)}:[{','.join(_number(float(x)) for x in a)}]"
        for k, a in store.arrays.items()
    )
    rest = json.dumps(
        {"figures": [f.spec() for f in figures], "animation": animation},
        allow_nan=False,
        separators=(",", ":"),
    )
    return json_for_script('{"arrays":{' + arrays + "}," + rest[1:])


def _e(text) -> str:
    return html.escape(str(text), quote=True)


def _table(headers, rows, num_cols=()) -> str:
    head = "".join(f"<th>{_e(h)}</th>" for h in headers)
    body = []
    for r in rows:
        cells = []
        for j, c in enumerate(r):
            cls = ' class="num"' if j in num_cols else ""
            cells.append(f"<td{cls}>{c}</td>")
        body.append("<tr>" + "".join(cells) + "</tr>")
    return f'<table class="t"><thead><tr>{head}</tr></thead><tbody>{"".join(body)}</tbody></table>'


def _badge(verdict: str) -> str:
    v = verdict.lower()
    cls = "yes" if v in ("yes", "confirmed") else ("partly" if v.startswith("partly") else "no")
    return f'<span class="badge {cls}">{_e(verdict)}</span>'


def _figure_html(fig: Figure) -> str:
    return (
        f'<figure class="fig"><h3>{_e(fig.title)}</h3>'
        f'<div class="plot" id="{_e(fig.id)}" style="height:{fig.height}px"></div>'
        f"<figcaption>{_e(fig.caption)}</figcaption></figure>"
    )


def _figs(figs: list[Figure], wide: bool = False) -> str:
    cls = "figs wide" if wide else "figs"
    return f'<div class="{cls}">' + "".join(_figure_html(f) for f in figs) + "</div>"


def _cards(items: list[tuple[str, str, str]]) -> str:
    out = []
    for k, v, cls in items:
        out.append(
            f'<div class="card"><div class="k">{_e(k)}</div>'
            f'<div class="v {cls}">{_e(v)}</div></div>'
        )
    return '<div class="cards">' + "".join(out) + "</div>"


def _player_html(anim: dict, chain) -> str:
    names = anim["link_names"]
    items = [
        f'<span><i style="background:{COLORS["links"][k % 5]}"></i>{_e(n)} '
        f"({anim['link_lengths'][k] * 100:.3g} cm)</span>"
        for k, n in enumerate(names)
    ]
    items += [
        f'<span><i style="background:{COLORS["slip"]}"></i>SLIP leg and point mass '
        "(stance only)</span>",
        '<span><i style="background:#111;height:8px;width:8px;border-radius:4px"></i>'
        "biped CoM (its path so far in grey)</span>",
        '<span><i style="background:#333;height:6px;width:8px"></i>footholds</span>',
    ]
    return (
        '<div class="player" id="player">'
        '<canvas aria-label="stick-figure animation of the hops"></canvas>'
        '<div class="controls">'
        '<button type="button" class="play" id="play" aria-pressed="false">Play</button>'
        '<label>speed <select class="speed" id="speed">'
        '<option value="0.05">0.05 x</option><option value="0.1" selected>0.1 x</option>'
        '<option value="0.25">0.25 x</option><option value="1">1 x (real time)</option>'
        "</select></label>"
        '<input type="range" class="frame-slider" id="frame-slider" min="0" max="0" value="0" '
        'step="1" aria-label="frame">'
        '<span class="frame-counter" id="frame-counter"></span></div>'
        f'<div class="legend">{"".join(items)}</div></div>'
    )


def _animation_spec(anim: dict, store: ArrayStore, hops: int) -> dict:
    nj = anim["joints_x"].shape[1]
    return {
        "t": store.add("anim.t", anim["t"]),
        "hop": store.add("anim.hop", anim["hop"]),
        "stance": store.add("anim.stance", anim["stance"]),
        "joints_x": store.add("anim.jx", anim["joints_x"].ravel()),
        "joints_y": store.add("anim.jy", anim["joints_y"].ravel()),
        "link_com_x": store.add("anim.lcx", anim["link_com_x"].ravel()),
        "link_com_y": store.add("anim.lcy", anim["link_com_y"].ravel()),
        "com_x": store.add("anim.cx", anim["com"][:, 0]),
        "com_y": store.add("anim.cy", anim["com"][:, 1]),
        "slip_x": store.add("anim.sx", anim["slip"][:, 0]),
        "slip_y": store.add("anim.sy", anim["slip"][:, 1]),
        "n_joints": nj,
        "hops": hops,
        "footholds": anim["footholds"],
        "bounds": anim["bounds"],
        "colors": {"links": COLORS["links"], "slip": COLORS["slip"]},
    }


def _hop_sections(run: RunData, store: ArrayStore, figures: list, notes: list) -> tuple:
    s, traj, chain = run.summary, run.trajectory, run.chain
    sections = []
    lam = None
    if s.get("floquet_multipliers"):
        lam = max(float(m["abs"]) for m in s["floquet_multipliers"])
    cards = [
        ("cycle time", f"{s['cycle_time_s']:.4g} s", ""),
        ("stance / flight", f"{s['stance_time_s']:.3g} / {s['flight_time_s']:.3g} s", ""),
        ("forward speed", f"{s['forward_speed_m_s']:.3g} m/s", ""),
        ("step length", f"{100 * s['step_length_m']:.3g} cm", ""),
        ("peak vertical ground force", f"{s['peak_grf_y_N']:.3g} N", ""),
        ("positive work per hop", f"{s['positive_work_J']:.3g} J", ""),
    ]
    for key in s:
        if key.startswith("peak_abs_tau_") and key.endswith("_Nm") and key.count("_") == 4:
            cards.append((f"peak |τ| {key[13:-3]}", f"{s[key]:.3g} N m", ""))
    cards.append(("eq. 11 residual", f"{s['periodicity_residual']:.2g}", ""))
    if lam is not None:
        cards.append(
            (
                "largest |multiplier|",
                f"{lam:.3g} ({'stable' if lam < 1 else 'unstable'})",
                "good" if lam < 1 else "bad",
            )
        )
    cards.append(("hops", str(s.get("hops", "?")), ""))
    sections.append(("overview", "Overview", "", _cards(cards)))

    rows = hop_report_rows(s, chain, run.gait)
    table = _table(
        ["quantity", "paper", "this run", "agrees", "verdict (computed from this run)"],
        [
            (
                _e(r.quantity),
                _e(r.paper),
                _e(r.this_run),
                _badge("yes" if r.agrees else "no"),
                _e(r.verdict),
            )
            for r in rows
        ],
        num_cols=(1, 2),
    )
    checks = "".join(f"<li>{_e(c)}</li>" for c in method_checks(s))
    sections.append(
        (
            "paper",
            "This run beside the paper",
            "The paper's values are read off its Figs. 4-8 and 12 (docs/method.md sec. 5); every "
            "verdict is computed from this run's numbers and its robot (the same rows as "
            "report.md).",
            table + f"<h3>Checks of the method</h3><ul class='checks'>{checks}</ul>",
        )
    )

    anim = animation_frames(traj, chain)
    anim_spec = _animation_spec(anim, store, int(s.get("hops", 1)))
    sections.append(
        (
            "animation",
            "Animation",
            f"{anim['t'].size} frames, one per ms of simulated time plus every touchdown and "
            "takeoff; true proportions and positions (equal scales, the ground at y = 0). "
            "Play, pause, or drag the slider.",
            _player_html(anim, chain),
        )
    )
    notes.append(
        f"Animation: {anim['t'].size} frames from trajectory.csv (the row at or after each "
        "1 ms step, and every phase's first and last row)."
    )

    rows_t = rows_for(traj)
    hop_figs = hop_figures(traj, rows_t, store, chain)
    figures += hop_figs
    sections.append(
        (
            "figures",
            "The paper's figures, from this run",
            "Drag to zoom, double-click to reset, hover for values; shaded: stance.",
            _figs(hop_figs),
        )
    )
    notes.append(
        f"Figures over time: {rows_t.plotted} of the {rows_t.total} rows of trajectory.csv "
        + (
            "(every row"
            if rows_t.stride == 1
            else f"(1 row in {rows_t.stride} within each phase, and each phase's first and last "
            "rows"
        )
        + f"), {_SIG} significant digits."
    )
    stab = stability_figures(run.gait, run.perturbation, store)
    if stab:
        figures += stab
        sections.append(
            (
                "stability",
                "Stability",
                "Floquet multipliers of the periodic gait (gait.json).",
                _figs(stab),
            )
        )
    return sections, anim_spec


def _failures_table(table, xname: str) -> str:
    failed = failed_rows(table)
    if not failed.any():
        return ""
    x = np.asarray(table[xname], float)
    reasons = np.asarray(table["reason"]).astype(str) if "reason" in table else [""] * failed.size
    rows = [(_e(f"{x[i]:.4g}"), _e(reasons[i])) for i in np.flatnonzero(failed)]
    return "<h3>Failed steps</h3>" + _table([xname, "reason"], rows, num_cols=(0,))


def render_report_html(run: RunData, name: str | None = None) -> str:
    """The report page of ``run`` (module docstring of :mod:`slipgait.viz.html`).

    ``name`` is the directory's name in the title (default ``run.path.name``; a job that builds
    its output in a temporary folder passes the final name).
    """
    name = run.path.name if name is None else name
    store = ArrayStore()
    figures: list[Figure] = []
    notes: list[str] = []
    sections: list[tuple[str, str, str, str]] = []
    anim_spec = None
    if run.is_hop_run:
        hop_sections, anim_spec = _hop_sections(run, store, figures, notes)
        sections += hop_sections
    if run.sweep is not None:
        figs, xlabel = sweep_figures(run.sweep, run.sweep_meta, store)
        figures += figs
        ok = int((~failed_rows(run.sweep)).sum())
        sections.append(
            (
                "sweep",
                "Gait family: the sweep",
                f"{ok} of {len(run.sweep['value'])} steps along the {xlabel} solved (sweep.csv).",
                _figs(figs, wide=True) + _failures_table(run.sweep, "value"),
            )
        )
    if run.library is not None:
        figs, fastest = library_figures(run.library, store)
        figures += figs
        speed_col = first_column(run.library, LIBRARY_COLUMNS["speed"])
        sections.append(
            (
                "library",
                "Gait library over forward speed",
                f"library.csv: {fastest}.",
                _figs(figs, wide=True) + _failures_table(run.library, speed_col),
            )
        )
    if run.comparison is not None:
        trajs = {}
        if run.trajectory is not None and not run.is_hop_run:
            trajs["meghdari"] = run.trajectory
        if run.kajita_trajectory is not None:
            trajs["kajita"] = run.kajita_trajectory
        figs, used = compare_figures(trajs, store)
        figures += figs
        rows, claims = compare_tables(run.comparison)
        body = _table(
            ["quantity", "SLIP synchronization", "Kajita (reconstructed)"],
            [tuple(_e(c) for c in r) for r in rows],
            num_cols=(1, 2),
        )
        if claims:
            body += "<h3>The paper's findings against these numbers</h3>" + _table(
                ["the paper says", "measured", "verdict", "why"],
                [
                    (
                        _e(c.get("claim", "")),
                        _e(c.get("measured", "")),
                        _badge(str(c.get("verdict", ""))),
                        _e(c.get("why", "")),
                    )
                    for c in claims
                ],
            )
        sections.append(
            (
                "compare",
                "SLIP synchronization against Kajita's method",
                "comparison.json: both methods from one touchdown state, one hop each.",
                body + (_figs(figs) if figs else ""),
            )
        )
        if used:
            notes.append(
                "Comparison figures: "
                + ", ".join(f"{r.plotted} of {r.total}" for r in used)
                + " rows of trajectory.csv and kajita_trajectory.csv."
            )
    if run.validation is not None:
        figs = validation_figures(run.validation, store)
        figures += figs
        body = _table(
            ["quantity", "value"],
            [(_e(a), _e(b)) for a, b in validation_table(run.validation)],
            num_cols=(1,),
        )
        sections.append(
            (
                "validation",
                "Independent check in MuJoCo",
                "validation.json.",
                body + (_figs(figs, wide=True) if figs else ""),
            )
        )
    if not sections:
        sections.append(
            (
                "empty",
                "Nothing to show",
                "This directory holds none of the files the report reads.",
                "",
            )
        )
    payload = _json_payload(store, figures, anim_spec)
    command = run.command or "?"
    from slipgait import __version__

    toc = "".join(f'<a href="#{_e(sid)}">{_e(title)}</a>' for sid, title, _, _ in sections)
    body = "".join(
        f'<section id="{_e(sid)}"><h2>{_e(title)}</h2>'
        + (f'<p class="lead">{_e(lead)}</p>' if lead else "")
        + content
        + "</section>"
        for sid, title, lead, content in sections
    )
    notes.append(
        f"{len(figures)} interactive figures drawn with plotly.js {PLOTLY_VERSION} (MIT "
        "license, embedded in this file; nothing is fetched). Rebuild this page with "
        f"<code>slipgait report {_e(name)}</code>."
    )
    notes_html = "".join(f"<li>{n}</li>" for n in notes)
    return (
        '<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
        f'<meta http-equiv="Content-Security-Policy" content="{_CSP}">'
        '<meta name="viewport" content="width=device-width, initial-scale=1">'
        f"<title>slipgait report: {_e(name)}</title>"
        f"<style>{_asset('report.css')}</style>"
        f"<script>{_script_safe(_asset('plotly-basic.min.js'))}</script>"
        "</head><body>"
        '<header class="top"><h1>slipgait report</h1>'
        f'<div class="sub">{_e(name)}: written by <code>slipgait {_e(command)}</code>; '
        f"slipgait {_e(__version__)}; Meghdari et al., J Intell Robot Syst 53:101-118 (2008)"
        f'</div><nav class="toc">{toc}<a href="#about">About this page</a></nav></header>'
        f"<main>{body}"
        f'<section id="about"><h2>About this page</h2><ul class="note">{notes_html}</ul>'
        "</section></main>"
        f'<script type="application/json" id="report-data">{payload}</script>'
        f"<script>{_script_safe(_asset('report.js'))}</script>"
        "</body></html>\n"
    )


def write_report_html(
    run_dir: str | Path, out: str | Path | None = None, chain=None, name: str | None = None
) -> Path:
    """Read the output directory ``run_dir`` and write its ``report.html`` (default
    ``run_dir/report.html``); returns the path written.

    ``chain`` (a :class:`~slipgait.models.chain.PlanarChain`) is the robot of a hop run, from
    its ``config.toml`` (``slipgait.io.config.load_config``); it is needed when the directory
    holds a hop run (see :mod:`slipgait.viz.html.data`).  ``name``: the directory's name in
    the page (default the name of ``run_dir``).  The file is written in place: callers
    that must never leave a partial file write :func:`render_report_html`'s text through
    ``slipgait.io.output.atomic_file`` instead (``slipgait report`` does).
    """
    run = read_run(run_dir, chain)
    path = Path(out) if out is not None else run.path / "report.html"
    path.write_text(render_report_html(run, name), encoding="utf-8")
    return path
