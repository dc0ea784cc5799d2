"""The demo's report: ``demo.json`` and the printed summary (r^2 beside the
paper's Tables 1 and 2, timings, every path it wrote); see :mod:`.demo`."""

from __future__ import annotations

import json
from pathlib import Path


def r2_lines(summary: dict) -> list[str]:
    """The r^2 per stage and DoF beside the paper's Tables 1 and 2 (and the compared models)."""

    def txt(value) -> str:
        return "neg." if value is None else f"{value:.4f}"

    n = summary.get("n_synergies", 2)
    paper_all = summary.get("paper_r2", {})
    compared = {int(k): v for k, v in summary.get("comparisons", {}).items() if v.get("r2")}
    tables = {"parameters": "Table 1", "coefficients": "Table 2"}
    head = f"{'stage':<14}{'DoF':<20}{f'N={n}':>8}{'paper':>8}"
    for m in sorted(compared):
        head += f"{f'N={m}':>9}{'paper':>8}"
    lines = [head + "   (paper: Cruz Ruiz et al. 2016)"]
    for stage, table in summary["r2"].items():
        for dof, value in table.items():
            paper = paper_all.get(f"{n}-synergy", {}).get(stage)
            row = f"{stage:<14}{dof:<20}{'nan' if value is None else txt(value):>8}"
            row += f"{txt(paper.get(dof)) if paper else '-':>8}"
            for m in sorted(compared):
                other = compared[m]["r2"].get(stage, {})
                ref = paper_all.get(f"{m}-synergy", {}).get(stage)
                row += f"{txt(other[dof]) if dof in other else '-':>9}"
                row += f"{txt(ref.get(dof)) if ref else '-':>8}"
            if stage in tables:
                row += f"   {tables[stage]}"
            lines.append(row)
    return lines


def write_report(out, scene, summary, shots, strip, animation, config_path, source, changes, timings) -> None:
    """demo.json and the printed summary: r^2 beside the paper's, timings, every path."""
    results_dir = out / "results"
    blend = out / "throwing.blend"
    report = json.loads((results_dir / "results.json").read_text())
    figures = sorted(str(results_dir / f) for f in report.get("figures", []))
    manifest = {
        "blend": str(blend),
        "results": str(results_dir / "results.json"),
        "figures": figures,
        "previews": shots,
        "strip": str(strip) if strip else None,
        "animation": str(animation) if animation else None,
        "config": str(config_path),
        "scene_config": str(out / "scene.toml"),
        "frames": [scene.frame_start, scene.frame_end],
        "fps": scene.render.fps,
        "r2": summary["r2"],
        "timings_s": {"solver": summary.get("timings_s", {}), "demo": timings},
    }
    (out / "demo.json").write_text(json.dumps(manifest, indent=1) + "\n", encoding="utf-8")
    print("\nr^2 of the replayed throw against the recording:")
    for line in r2_lines(summary):
        print("  " + line)
    print("\ntimings (s):")
    for name, secs in summary.get("timings_s", {}).items():
        print(f"  solver {name:<20}{secs:8.1f}")
    for name, secs in timings.items():
        print(f"  demo   {name:<20}{secs:8.1f}")
    print("\noutputs:")
    print(f"  scene:    {blend}  (frames {scene.frame_start}-{scene.frame_end} at {scene.render.fps} fps)")
    print(f"  results:  {results_dir / 'results.json'}  (CSVs, model.xml, config.toml beside it)")
    for f in figures:
        print(f"  figure:   {f}")
    for shot in shots:
        print(
            f"  preview:  {shot['file_front']}  {Path(shot['file_side']).name}  ({shot['name']}, t = {shot['time_s']:.2f} s)"
        )
    if strip:
        print(f"  strip:    {strip}  (frames and colour legend)")
    if animation:
        print(f"  animation: {animation}  (the replayed throw, real time)")
    print(f"  config:   {config_path}  (scene's own: {out / 'scene.toml'})")
    if changes:
        print(f"            = {source} with {', '.join(changes)}")
    print(f"  manifest: {out / 'demo.json'}")
