#!/usr/bin/python3
"""Charts of scripts/bench from the CSV files in DIR (written there as PNG).

  /usr/bin/python3 scripts/bench_charts.py DIR [CHART ...]   (CHART: errorCost, ..., flythrough, scene)

Each chart has a title, axes with units, a legend and a caption naming the meshes, the command
and the machine (DIR/run.json). Charts whose CSV is absent are skipped with a message.
"""
import csv
import json
import os
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

plt.rcParams["figure.titlesize"] = 11

COLORS = {"paper": "tab:blue", "center": "tab:orange", "discrete": "tab:red", "cross-fade": "tab:green"}


def read(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def caption(fig, run, what):
    m = run["machine"]
    fig.text(0.01, 0.005, f"{what}. `{run['command']}`, {run['date']}; {m['cpu']}, {m['cores']} cores, "
             f"{m['memory_gib']} GiB, load {m['load']}.", fontsize=7, ha="left", va="bottom", wrap=True)


def grid(n, w=4.2, h=3.4):
    cols = min(n, 4)
    rows = (n + cols - 1) // cols
    fig, axes = plt.subplots(rows, cols, figsize=(max(w * cols, 9.0), h * rows + 0.6), squeeze=False)
    for ax in axes.flat[n:]:
        ax.set_visible(False)
    return fig, list(axes.flat)


def save(fig, out, name):
    fig.tight_layout(rect=(0, 0.05, 1, 0.95))
    fig.savefig(os.path.join(out, name), dpi=110)
    plt.close(fig)
    print("wrote", os.path.join(out, name))


def meshesOf(rows):
    seen = []
    for r in rows:
        if r["mesh"] not in seen:
            seen.append(r["mesh"])
    return seen


def errorCost(out, run):
    run = run.get("quality_run", run)
    p = os.path.join(out, "error_cost_pareto.csv")
    if not os.path.exists(p):
        print("error_cost_pareto.csv absent (bench_quality not run): chart 1 skipped")
        return
    rows = read(p)
    meshes = meshesOf(rows)
    fig, axes = grid(len(meshes))
    for ax, mesh in zip(axes, meshes):
        mr = [r for r in rows if r["mesh"] == mesh]
        cams = sorted({int(r["camera"]) for r in mr})
        cam = cams[len(cams) // 2]
        cr = [r for r in mr if int(r["camera"]) == cam]
        for method in sorted({r["method"] for r in cr}):
            # lines follow the level / chain step, not the cost
            mr2 = sorted((r for r in cr if r["method"] == method), key=lambda r: float(r["param"]))
            pts = [(float(r["render_ms"]), float(r["rmse"])) for r in mr2]
            style = "-o" if method in ("svo_discrete", "svo_cube_discrete", "mesh_lod") else "*"
            if method.startswith("svo_cube_"):
                style = "--x" if style == "-o" else "x"  # cubes: crosses, so colours may repeat
            lab = method + (" (0 = coarsest level)" if method in ("svo_discrete", "svo_cube_discrete") else " (0 = full mesh)" if method == "mesh_lod" else "")
            ax.plot([p[0] for p in pts], [p[1] for p in pts], style, ms={"*": 9, "x": 7}.get(style, 4), label=lab)
        front = sorted((float(r["render_ms"]), float(r["rmse"])) for r in cr if r["pareto"] == "1")
        ax.step([p[0] for p in front], [p[1] for p in front], "k--", where="post", lw=1, label="Pareto frontier")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("render time per frame (ms)")
        ax.set_ylabel("RMSE vs Embree mesh reference (sRGB [0,1])")
        ax.set_title(f"{mesh}, camera {cam}", fontsize=9)
        ax.legend(fontsize=6)
    fig.suptitle("Error against cost: SVO levels and continuous LOD policies vs the meshoptimizer LOD chain")
    caption(fig, run, "Meshes " + ", ".join(meshes) + " (middle dolly camera of each)")
    save(fig, out, "error_cost.png")


def errorMemory(out, run):
    run = run.get("quality_run", run)
    p = os.path.join(out, "error_memory.csv")
    if not os.path.exists(p):
        print("error_memory.csv absent (bench_quality not run): chart 2 skipped")
        return
    rows = read(p)
    meshes = meshesOf(rows)
    fig, axes = grid(len(meshes))
    for ax, mesh in zip(axes, meshes):
        for method, label in (("svo_level", "SVO levels 0..L"), ("mesh_lod", "mesh LOD chain")):
            pts = sorted((float(r["bytes"]), float(r["psnr_db"])) for r in rows if r["mesh"] == mesh and r["method"] == method)
            ax.plot([p[0] / 1024 for p in pts], [p[1] for p in pts], "-o", ms=4, label=label)
        ax.set_xscale("log")
        ax.set_xlabel("memory (KiB)")
        ax.set_ylabel("PSNR against the mesh reference (dB, sRGB)")
        ax.set_title(mesh, fontsize=9)
        ax.legend(fontsize=7)
    fig.suptitle("Error against memory: SVO levels vs mesh LOD chain (camera 0)")
    caption(fig, run, "Meshes " + ", ".join(meshes))
    save(fig, out, "error_memory.png")


def sweep(out, run):
    rows = read(os.path.join(out, "sweep.csv"))
    summ = {(r["mesh"], r["transition"]): r for r in read(os.path.join(out, "sweep_summary.csv"))}
    meshes = meshesOf(rows)
    fig, axes = grid(len(meshes))
    for ax, mesh in zip(axes, meshes):
        for t in COLORS:
            pts = [(float(r["lambda_mid"]), float(r["step_diff"])) for r in rows if r["mesh"] == mesh and r["transition"] == t]
            if not pts:
                continue
            C = float(summ[(mesh, t)]["continuity_ratio"])
            ax.plot([p[0] for p in pts], [p[1] for p in pts], "-o", ms=3, color=COLORS[t], label=f"{t} (C = {C:.2f})")
        L = next(r["level"] for r in rows if r["mesh"] == mesh)
        ax.set_xlabel(f"lambda (mid-step), level {L} to {int(L) + 1}")
        ax.set_ylabel("step difference S_k (mean |dI|, sRGB [0,1])")
        ax.set_yscale("symlog", linthresh=1e-4)
        ax.set_title(mesh, fontsize=9)
        ax.legend(fontsize=7)
    fig.suptitle("Lambda sweep across one level, static camera: step differences and continuity ratio C")
    caption(fig, run, "Meshes " + ", ".join(meshes) + f"; {run['width']}x{run['height']}, default framing camera")
    save(fig, out, "sweep.png")


def flythrough(out, run):
    """Per mesh and path: the detrended residual r_t of the normalised temporal error against the
    finest level on the same path (docs/BENCHMARKS.md "Metrics"), one curve per transition, pops
    marked, the legend counting them."""
    p = os.path.join(out, "flythrough.csv")
    if not os.path.exists(p):
        print("flythrough.csv absent: fly-through chart skipped")
        return
    rows = read(p)
    run = run.get("flythrough_run", run)
    meshes = meshesOf(rows)
    paths = []
    for r in rows:
        if r["path"] not in paths:
            paths.append(r["path"])
    fig, axes = grid(len(meshes) * len(paths))
    i = 0
    for path in paths:
        for mesh in meshes:
            ax = axes[i]
            i += 1
            for t in COLORS:
                rr = [r for r in rows if r["mesh"] == mesh and r["path"] == path and r["transition"] == t
                      and r["residual_svo"] != ""]
                if not rr:
                    continue
                x = [int(r["frame"]) for r in rr]
                y = [float(r["residual_svo"]) for r in rr]
                npop = sum(int(r["pop_svo"]) for r in rr)
                ax.plot(x, y, "-", lw=1, color=COLORS[t], label=f"{t} ({npop} pops)")
                px = [int(r["frame"]) for r in rr if r["pop_svo"] == "1"]
                py = [float(r["residual_svo"]) for r in rr if r["pop_svo"] == "1"]
                ax.plot(px, py, "x", ms=7, mew=2, color=COLORS[t])
            ax.axhline(0.0, color="k", lw=0.5)
            ax.set_xlabel("frame")
            ax.set_ylabel("residual r_t (sRGB [0,1] per covered px)")
            ax.set_title(f"{mesh}, {path}", fontsize=9)
            ax.legend(fontsize=6)
    fig.suptitle("Fly-through: excess change per covered pixel against the finest level (4x4 ssaa) on the same path, "
                 "detrended (x = pop, score > 5)")
    caption(fig, run, "Meshes " + ", ".join(meshes) + f"; {run['width']}x{run['height']}, --lod auto --policy screen-error")
    save(fig, out, "flythrough.png")


def bake(out, run):
    p = os.path.join(out, "bake.csv")
    rows = read(p)

    def col(prefix):
        k = next(k for k in rows[0] if k.startswith(prefix))
        return [float(r[k]) for r in rows]
    res = [int(r["resolution"]) for r in rows]
    fig, axes = plt.subplots(1, 2, figsize=(10, 4.2))
    axes[0].plot(res, col("bake"), "-o", label="svo-bake: voxelize + levels + fade")
    axes[0].plot(res, col("meshToVolume alone"), "-s", label="OpenVDB meshToVolume alone")
    axes[0].set_ylabel("time (s, median)")
    axes[1].plot(res, col("peak RSS svo-bake"), "-o", label="svo-bake")
    axes[1].plot(res, col("peak RSS meshToVolume"), "-s", label="meshToVolume alone")
    axes[1].set_ylabel("peak RSS (MiB)")
    for ax in axes:
        ax.set_xscale("log", base=2)
        ax.set_yscale("log")
        ax.set_xlabel("resolution (voxels per side)")
        ax.legend(fontsize=8)
    axes[0].set_title("bake time", fontsize=9)
    axes[1].set_title("peak memory", fontsize=9)
    fig.suptitle("Bake time and peak memory against resolution, beside OpenVDB voxelization alone")
    caption(fig, run, f"Mesh {run.get('bake_mesh', '?')} (scripts/bench-bake)")
    save(fig, out, "bake.png")


def lodEval(out, run):
    rows = read(os.path.join(out, "lod_eval.csv"))
    ev = [r for r in rows if r["benchmark"].startswith("eval/")]
    rend = [r for r in rows if r["benchmark"].startswith("render/")]
    names = [r["benchmark"][5:] for r in ev]
    x = range(len(ev))
    fig, ax = plt.subplots(figsize=(10, 4.6))
    ax.bar([i - 0.2 for i in x], [float(r["wall_ms_per_iteration"]) for r in ev], 0.4, label="LOD evaluation (ms)")
    ax.bar([i + 0.2 for i in x], [float(r["render_ms"]) for r in ev], 0.4, label="render at the chosen lambda (ms)")
    if rend:
        ax.axhline(float(rend[0]["wall_ms_per_iteration"]), color="k", ls="--", lw=1, label="render, finest level (ms)")
    ax.set_xticks(list(x))
    ax.set_xticklabels(names, rotation=20, ha="right", fontsize=7)
    ax.set_yscale("log")
    ax.set_ylabel("time per frame (ms)")
    ax.legend(fontsize=8)
    fig.suptitle("LOD evaluation cost per policy beside the render time (CPU renderer)")
    caption(fig, run, f"bench_lod on {run.get('eval_mesh', '?')} baked at {run['resolution']}^3, default framing camera")
    save(fig, out, "lod_eval.png")


SCENE_STYLE = {"svo_target": ("tab:blue", "SVO, SceneLod targets (no budget)"),
               "svo_budget": ("tab:green", "SVO, SceneLod with the voxel budget"),
               "svo_uniform": ("tab:olive", "SVO, one lambda offset at the budget's voxels"),
               "svo_finest": ("tab:purple", "SVO, finest level"),
               "embree_full": ("k", "Embree instancing, full mesh"),
               "embree_lod": ("tab:red", "Embree instancing, meshoptimizer LOD chain")}


def scene(out, run):
    """Part 7: frame time, PSNR against Embree at full detail and voxels drawn against K, the fixed
    view solid and the fly-over dashed."""
    p = os.path.join(out, "scene.csv")
    if not os.path.exists(p):
        print("scene.csv absent (bench_scene not run): chart 7 skipped")
        return
    rows = read(p)
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.8))
    for method, (color, label) in SCENE_STYLE.items():
        for view, ls in (("fixed", "-"), ("flyover", "--")):
            rs = sorted((r for r in rows if r["method"] == method and r["view"] == view), key=lambda r: int(r["count"]))
            if not rs:
                continue
            k = [int(r["count"]) for r in rs]
            lab = f"{label} ({view})"
            axes[0].plot(k, [float(r["frame_ms"]) for r in rs], ls, color=color, marker="o", ms=3, label=lab)
            if method != "embree_full":
                axes[1].plot(k, [float(r["psnr_db"]) for r in rs], ls, color=color, marker="o", ms=3, label=lab)
            if method.startswith("svo"):
                axes[2].plot(k, [max(float(r["voxels_drawn"]), 1.0) for r in rs], ls, color=color, marker="o", ms=3,
                             label=lab)
    budget = [float(r["budget_voxels"]) for r in rows]
    if budget:
        axes[2].axhline(budget[0], color="tab:green", lw=0.8, ls=":", label=f"budget {int(budget[0]):,} voxels")
    for ax, yl, t in ((axes[0], "frame time, render call (ms, median)", "Frame time"),
                      (axes[1], "PSNR vs Embree full detail (dB, sRGB)", "Error"),
                      (axes[2], "voxels drawn per frame", "Voxels drawn")):
        ax.set_xscale("log", base=2)
        ax.set_xlabel("instances K")
        ax.set_ylabel(yl)
        ax.set_title(t, fontsize=9)
        ax.grid(True, which="both", alpha=0.3)
    axes[0].set_yscale("log")
    axes[2].set_yscale("log")
    axes[0].legend(fontsize=6)
    axes[2].legend(fontsize=6)
    w, h = rows[0]["width"], rows[0]["height"]
    fig.suptitle(f"Scene scale curve: K instances, {w}x{h}, CPU scene renderer against Embree instancing")
    caption(fig, run.get("scene_run", run), "bench_scene per K (scripts/bench part 7); solid: fixed camera, dashed: fly-over")
    save(fig, out, "scene.png")


def main():
    out = sys.argv[1]
    only = sys.argv[2:]  # chart names (e.g. flythrough); default: all
    run = json.load(open(os.path.join(out, "run.json")))
    for f in (errorCost, errorMemory, sweep, flythrough, bake, lodEval, scene):
        if not only or f.__name__ in only:
            f(out, run)
    return 0


if __name__ == "__main__":
    sys.exit(main())
