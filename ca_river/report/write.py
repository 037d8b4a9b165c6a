"""``report.html`` (self-contained: figures as base64 PNG, no outside link) and ``report.md`` (figures beside it)."""

from __future__ import annotations

import base64
import html
from dataclasses import dataclass
from pathlib import Path

from ca_river.report.figures import Figure
from ca_river.report.targets import TOLERANCES, Check, Target, verdict
from ca_river.running.io import atomic_write_text


@dataclass
class Row:
    """One target's row: its checks, verdict, figure and the command behind its numbers."""

    target: Target
    checks: list
    verdict: str
    figure: str          # a key of the figures that exist, or ""
    command: str
    fast: bool
    older: str = ""      # the experiments behind it that ran on an older generation of the rules, in words

    @property
    def verdict_text(self) -> str:
        """The verdict, with the older generation its numbers come from where they do."""
        return self.verdict + (f" (measured on an older model: {self.older})" if self.older else "")


def model_text(check: Check) -> str:
    """The model's value of a check: median, unit and spread over runs, or that there is none."""
    if not check.finite:
        return "-"
    unit = f" {check.unit}" if check.unit else ""
    return f"{check.value:.3g}{unit} ({check.spread()})"


def _esc(text: str) -> str:
    return html.escape(str(text), quote=True)


STYLE = """body{font-family:sans-serif;margin:1.5em;max-width:1500px}table{border-collapse:collapse;width:100%}
td,th{border:1px solid #bbb;padding:4px 6px;vertical-align:top;font-size:13px}th{background:#eee}
.met{background:#d9f2d9}.missed{background:#f8d7d7}.nm{background:#eee}code{font-size:11px;word-break:break-all}
.pair{display:flex;gap:12px;flex-wrap:wrap;align-items:flex-start}.pair img{max-width:640px;border:1px solid #ccc}
.fast{color:#a00;font-weight:bold}ul{margin:0;padding-left:1.1em}"""


def _verdict_class(v: str) -> str:
    return {"met": "met", "missed": "missed"}.get(v, "nm")


def _used(rows: list[Row], figures: dict[str, Figure]) -> list[str]:
    """The figures the rows name, and the error-against-run-time figure, in the figures' own order."""
    named = {r.figure for r in rows if r.figure} | {"error_vs_runtime"}
    return [key for key in figures if key in named]


def html_report(header: list[tuple[str, str]], rows: list[Row], figures: dict[str, Figure]) -> str:
    """The whole HTML page: header table, one row per target, the figures and the tolerance table."""
    out = ["<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'><title>ca_river report</title>",
           f"<style>{STYLE}</style></head><body><h1>ca_river against the paper's targets</h1>",
           "<table id='header'>" + "".join(f"<tr><th>{_esc(k)}</th><td>{_esc(v)}</td></tr>" for k, v in header)
           + "</table>", "<h2>Targets</h2><table id='targets'><tr><th>#</th><th>observable</th><th>paper</th>"
           "<th>reading used</th><th>model (median, spread over runs)</th><th>verdict</th><th>figure</th>"
           "<th>command</th></tr>"]
    for row in rows:
        fast = "<span class='fast'>fast run: </span>" if row.fast else ""
        checks = "".join(f"<li>{_esc(c.what)}: <b>{_esc(model_text(c))}</b> (paper {_esc(c.paper)})"
                         f" &mdash; {_esc(verdict(c)[1])}</li>" for c in row.checks)
        fig = f"<a href='#fig-{row.figure}'>{_esc(figures[row.figure].title)}</a>" if row.figure else "-"
        out.append(f"<tr class='target' id='row-{row.target.id}'><td>{row.target.id}</td>"
                   f"<td>{_esc(row.target.observable)}</td><td>{_esc(row.target.paper)}</td>"
                   f"<td>{_esc(row.target.reading or '-')}</td><td>{fast}<ul>{checks}</ul></td>"
                   f"<td class='verdict {_verdict_class(row.verdict)}'>{fast}{_esc(row.verdict_text)}</td>"
                   f"<td>{fig}</td><td><code>{_esc(row.command)}</code></td></tr>")
    out.append("</table><h2>Figures: the model beside the paper's analogue (drawn from its text)</h2>")
    for key in _used(rows, figures):
        f = figures[key]
        if f.model is None and f.paper is None:
            continue
        images = "".join(f"<figure><img alt='{_esc(label + ': ' + f.title)}' src='data:image/png;base64,"
                         f"{base64.b64encode(png).decode()}'><figcaption>{label}</figcaption></figure>"
                         for label, png in (("model", f.model), ("paper (from its text)", f.paper)) if png)
        missing = "" if f.model else "<p>The model's figure: not drawn by the experiment outputs read.</p>"
        out.append(f"<h3 id='fig-{key}'>{_esc(f.title)}</h3><p>{_esc(f.caption)}</p>{missing}"
                   f"<div class='pair'>{images}</div>")
    out.append("<h2 id='tolerances'>Tolerances (ca_river/report/targets.py, TOLERANCES)</h2><table>"
               "<tr><th>name</th><th>rule</th><th>source</th></tr>" + "".join(
                   f"<tr><td>{k}</td><td>{_esc(t.kind)} {t.amount:g}</td><td>{_esc(t.source)}</td></tr>"
                   for k, t in TOLERANCES.items()) + "</table></body></html>")
    return "\n".join(out)


def _md(text: str) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


def markdown_report(header: list[tuple[str, str]], rows: list[Row], figures: dict[str, Figure],
                    figure_files: dict[str, dict[str, str]]) -> str:
    """The Markdown twin of :func:`html_report`; figures are files named in ``figure_files``."""
    out = ["# ca_river against the paper's targets", "", "| | |", "| --- | --- |"]
    out += [f"| {_md(k)} | {_md(v)} |" for k, v in header]
    out += ["", "## Targets", "", "| # | observable | paper | reading used | model (median, spread over runs) | verdict |"
            " figure | command |", "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    for row in rows:
        fast = "**fast run:** " if row.fast else ""
        checks = "<br>".join(f"{_md(c.what)}: **{_md(model_text(c))}** (paper {_md(c.paper)}) - {_md(verdict(c)[1])}"
                             for c in row.checks)
        fig = f"[{_md(figures[row.figure].title)}](#{row.figure})" if row.figure else "-"
        out.append(f"| {row.target.id} | {_md(row.target.observable)} | {_md(row.target.paper)} | "
                   f"{_md(row.target.reading or '-')} | {fast}{checks} | {fast}{_md(row.verdict_text)} | {fig} | "
                   f"`{_md(row.command)}` |")
    out += ["", "## Figures", ""]
    for key, files in figure_files.items():
        out += [f"### {figures[key].title}", f'<a id="{key}"></a>', "", _md(figures[key].caption), ""]
        out += [f"![{label}]({name})" for label, name in files.items()] + [""]
    out += ["## Tolerances (`ca_river/report/targets.py`, `TOLERANCES`)", "", "| name | rule | source |",
            "| --- | --- | --- |"]
    out += [f"| {k} | {t.kind} {t.amount:g} | {_md(t.source)} |" for k, t in TOLERANCES.items()]
    return "\n".join(out) + "\n"


def write_report(out: Path, header, rows: list[Row], figures: dict[str, Figure]) -> tuple[Path, Path]:
    """Write ``report.html``, ``report.md`` and ``figures/*.png`` into ``out``; return the two reports' paths."""
    out = Path(out)
    (out / "figures").mkdir(parents=True, exist_ok=True)
    used = _used(rows, figures)
    files: dict[str, dict[str, str]] = {}
    for key in used:
        for label, png in (("model", figures[key].model), ("paper", figures[key].paper)):
            if png:
                name = f"figures/{key}_{label}.png"
                (out / name).write_bytes(png)
                files.setdefault(key, {})[label] = name
    html_path, md_path = out / "report.html", out / "report.md"
    atomic_write_text(html_path, html_report(header, rows, figures))
    atomic_write_text(md_path, markdown_report(header, rows, figures, files))
    return html_path, md_path
