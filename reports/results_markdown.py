"""docs/RESULTS.md from results/report/scores.json (what `reports/results.py evaluate` wrote)."""

from __future__ import annotations

import math

# (key, label, True when higher is better, {set: target}), metric frame. The synthetic targets are
# about the paper's own figures for its method (DOI 10.1145/3731149: IoU 0.77, CD-J2J 0.034,
# connectivity accuracy 0.965) and a skinning L1 below its 0.43; the real targets are what a user
# needs from a model trained on few real rigs: clearly better than random surface points.
TARGETS = (
    ("iou", "joint IoU", True, {"synthetic": 0.75, "real": 0.45}),
    ("precision", "joint precision", True, {"synthetic": 0.75}),
    ("recall", "joint recall", True, {"synthetic": 0.75}),
    ("cd_j2j", "CD-J2J", False, {"synthetic": 0.035, "real": 0.06}),
    ("cd_j2b", "CD-J2B", False, {}),
    ("cd_b2b", "CD-B2B", False, {"synthetic": 0.03}),
    ("connectivity_accuracy", "connectivity accuracy (GT joints)", True, {"synthetic": 0.95}),
    ("skin_avg_l1", "skinning avg L1 (GT skeleton)", False, {"synthetic": 0.40, "real": 0.60}),
)
IOU_TARGET = next(targets["synthetic"] for key, _, _, targets in TARGETS if key == "iou")
COLUMNS = (
    ("iou", "IoU"),
    ("precision", "prec."),
    ("recall", "rec."),
    ("cd_j2j", "CD-J2J"),
    ("cd_j2b", "CD-J2B"),
    ("cd_b2b", "CD-B2B"),
    ("connectivity_accuracy", "conn. acc."),
    ("skin_avg_l1", "skin avg L1"),
)
METHODS = {  # name in scores.json -> the row's label
    "model": "**model**",
    "random": "random surface points, random tree",
    "spanning_tree": "minimum spanning tree (connectivity)",
    "nearest_bone": "nearest bone (skinning)",
    "bone_heat": "Blender bone heat (skinning)",
}
SETS = {
    "synthetic": (
        "Synthetic held-out shapes",
        "`rig-data synth --num 200 --seed 99`, all three splits: no training run uses seed 99, and "
        "an asset is drawn from the generator seeded by (seed, index), so none is a training shape.",
    ),
    "real": (
        "Real test assets",
        "the test split of `data/real` (`rig-data packages`, docs/converting.md): split by source "
        "package, so no test asset comes from a package the model could have trained on.",
    ),
}


def _number(value) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "-"
    return f"{value:.3f}"


def _settings(values: dict) -> str:
    return ", ".join(f"{key} {'not set' if value is None else value}" for key, value in values.items())


def _table(header: list[str], rows: list[list[str]]) -> list[str]:
    return [
        "| " + " | ".join(header) + " |",
        "|" + "---|" * len(header),
        *("| " + " | ".join(r) + " |" for r in rows),
    ]


def _met(value, target: float, higher: bool) -> str:
    if value is None:
        return "-"
    return "yes" if (value >= target if higher else value <= target) else "no"


def target_rows(sets: dict) -> list[list[str]]:
    """Each targeted metric of the model on every set's whole set, its target there and whether it is met."""
    rows = []
    for key, label, higher, targets in TARGETS:
        cells = [label]
        for name, data in sets.items():
            value, target = data["all"]["methods"]["model"].get(key), targets.get(name)
            cells += [
                _number(value),
                "-" if target is None else f"{'>=' if higher else '<='} {target}",
                "-" if target is None else _met(value, target, higher),
            ]
        rows.append(cells)
    return rows


def curve_trend(curve: list[dict], metric: str, hours: float = 2.0) -> tuple[float, float, float, int] | None:
    """A validation curve's trend in `metric` (`benchmarks/learning_curve.py`'s CSV rows, as
    floats): the least-squares line through its rows of the last `hours` training hours, as its
    values at the first and the last of them, its change per training hour and the number of
    rows; None with fewer than 3 rows there. A line evens out validation's row-to-row noise,
    which two rows against two can mistake for a trend."""
    end = curve[-1]["minutes"] if curve else 0.0
    window = [r for r in curve if r["minutes"] >= end - 60 * hours]
    if len(window) < 3:
        return None
    x = [r["minutes"] / 60 for r in window]
    y = [r[metric] for r in window]
    x_mean, y_mean = sum(x) / len(x), sum(y) / len(y)
    slope = sum((a - x_mean) * (b - y_mean) for a, b in zip(x, y)) / sum((a - x_mean) ** 2 for a in x)
    return y_mean + slope * (x[0] - x_mean), y_mean + slope * (x[-1] - x_mean), slope, len(window)


def missed_section(sets: dict, curve: list[dict] | None) -> list[str]:
    """The targets the model misses, by how much, and what the training curve says of more hours."""
    missed = []
    for key, label, higher, targets in TARGETS:
        for name, target in targets.items():
            value = sets.get(name, {}).get("all", {}).get("methods", {}).get("model", {}).get(key)
            if value is not None and _met(value, target, higher) == "no":
                missed.append(
                    f"- {label}, {name}: {value:.3f} against {target} (short by {abs(value - target):.3f})"
                )
    if not missed:
        return []
    lines = ["## Where targets are missed", "", *missed, ""]
    trends = {metric: curve_trend(curve or [], f"val/{metric}") for metric in ("iou", "cd_j2j")}
    if all(trends.values()):
        (iou_before, iou_last, iou_rate, count), (cd_before, cd_last, cd_rate, _) = (
            trends["iou"],
            trends["cd_j2j"],
        )
        last = curve[-1]
        if iou_last >= IOU_TARGET:
            outlook = "Validation already reaches the synthetic IoU target: the gap is the test sets' own."
        elif iou_rate <= 0 or (IOU_TARGET - iou_last) / iou_rate > last["minutes"] / 60:
            outlook = (
                "The curve is about flat: at that rate the synthetic IoU target is more training hours away "
                "than the run has trained in all, so more hours of this recipe will not close it."
            )
        else:
            outlook = (
                f"At that rate the synthetic IoU target would need about {(IOU_TARGET - iou_last) / iou_rate:.1f} "
                "more training hours on validation; the rate came as the learning rate decayed, so it will not "
                "simply hold, and the test sets score lower than validation (more varied shapes, other "
                "sources): a lower bound."
            )
        lines += [
            f"The training curve (results/campaign/small.csv: validation shapes of the training seed, "
            f"{last['step']:,.0f} steps, {last['minutes'] / 60:.2f} training hours): a least-squares line through "
            f"its {count} rows of the last 2 training hours goes IoU {iou_before:.3f} -> {iou_last:.3f} "
            f"({iou_rate:+.3f} per training hour), "
            f"CD-J2J {cd_before:.4f} -> {cd_last:.4f} ({cd_rate:+.4f} per hour), the learning rate "
            f"{last['lr']:.2g} at the last row. {outlook} What was tried, stretch by stretch: "
            "results/campaign/README.md.",
            "",
        ]
    return lines


def baseline_rows(sets: dict) -> list[list[str]]:
    """Whether the model beats each baseline on its own metric, on every whole set."""
    checks = (
        ("random", "iou", True),
        ("random", "cd_j2j", False),
        ("random", "connectivity_accuracy", True),
        ("spanning_tree", "connectivity_accuracy", True),
        ("nearest_bone", "skin_avg_l1", False),
        ("bone_heat", "skin_avg_l1", False),
    )
    rows = []
    for method, key, higher in checks:
        cells = [f"{dict(COLUMNS)[key]}: model against {METHODS[method]}"]
        for data in sets.values():
            methods = data["all"]["methods"]
            model, baseline = methods["model"].get(key), methods.get(method, {}).get(key)
            better = (
                "-"
                if model is None or baseline is None
                else "yes"
                if (model > baseline if higher else model < baseline)
                else "no"
            )
            cells += [f"{_number(model)} / {_number(baseline)}", better]
        rows.append(cells)
    return rows


def category_table(data: dict) -> list[str]:
    """Every method on every category, then on the whole set."""
    rows = []
    groups = [(name, entry) for name, entry in data["categories"].items()] + [("**all**", data["all"])]
    for name, entry in groups:
        for method, label in METHODS.items():
            values = entry["methods"].get(method, {})
            cells = [_number(values.get(key)) for key, _ in COLUMNS]
            if all(cell == "-" for cell in cells):
                cells = ["not measured"] + cells[1:]
            rows.append([name, str(entry["shapes"]), label, *cells])
    return _table(["category", "shapes", "method", *(label for _, label in COLUMNS)], rows)


def model_notes(data: dict) -> list[str]:
    """Joint counts of the model's skeletons and what bone heat left unweighted, by category."""
    rows = []
    for name, entry in [*data["categories"].items(), ("all", data["all"])]:
        model, heat = entry["methods"]["model"], entry["methods"].get("bone_heat", {})
        unweighted = heat.get("num_unweighted_vertices")
        share = (
            f"{int(unweighted)} of {int(heat['num_vertices'])} ({unweighted / heat['num_vertices']:.1%})"
            if unweighted is not None and heat.get("num_vertices")
            else "-"
        )
        rows.append(
            [
                name,
                str(int(model.get("num_invalid") or 0)),
                _number(model.get("predicted_joints")),
                _number(model.get("joint_count_error")),
                _number(model.get("edit_distance")),
                share,
            ]
        )
    lines = _table(
        [
            "category",
            "no joint",
            "model joints",
            "abs(joints - GT)",
            "tree edit dist.",
            "bone heat: unweighted vertices",
        ],
        rows,
    )
    failed = data["all"]["methods"].get("bone_heat", {}).get("failed") or []
    if failed:
        lines += [
            "",
            f"Bone heat could not rig {len(failed)} shape(s), scored with every vertex unweighted: "
            + "; ".join(failed)
            + ".",
        ]
    if data.get("unreadable"):
        lines += ["", "Unreadable samples, not scored: " + "; ".join(data["unreadable"]) + "."]
    skipped = {k: v for entry in data["categories"].values() for k, v in entry.get("skipped", {}).items()}
    if skipped:
        lines += [
            "",
            "Samples `evaluate` skipped: "
            + ", ".join(f"{n} {reason}" for reason, n in skipped.items())
            + ".",
        ]
    return lines


def set_section(name: str, data: dict) -> list[str]:
    title, origin = SETS.get(name, (name, ""))
    packages: dict[str, int] = {}
    for entry in data["categories"].values():
        for package, count in entry["packages"].items():
            packages[package] = packages.get(package, 0) + count
    sources = ", ".join(f"{package} ({count})" for package, count in sorted(packages.items()))
    return [
        f"## {title}",
        "",
        f"{data['all']['shapes']} shapes from `{data['data']}`: {origin} Sources: {sources}.",
        "",
        *category_table(data),
        "",
        *model_notes(data),
        "",
    ]


def results_markdown(
    scores: dict,
    gallery: str | None,
    gallery_titles: list[str],
    curve: list[dict] | None = None,
    sections: list[str] = (),
) -> str:
    """The whole report; `curve`: the shipped model's validation curve (CSV rows as floats);
    `sections`: markdown lines placed after the targets (the ablations)."""
    source = scores["provenance"]
    sets = scores["sets"]
    model = source["model"]
    config, generation = model["config"], model["generation"]
    settings = next(iter(sets.values()))["settings"] if sets else {}
    limit = source.get("limit")
    lines = [
        "# Results",
        "",
        "<!-- written by `python reports/results.py report` from results/report/scores.json; do not edit by hand -->",
        "",
        f"The model `{model['path']}` (weights sha256 {model['sha256']}...: {config['depth']} layers of width "
        f"{config['width']}, {config['num_points']} input points, joint head {config['joint_head']}, joint "
        f"pointer {'on' if config.get('joint_pointer') else 'off'}) against simple baselines, on synthetic "
        "held-out shapes and on real rigged assets, by category. "
        f"Scored at commit {source['commit']} on {source['date']} ({source['machine']}; {source['seconds']} s) by "
        f"`{source['command']}`; every number below comes from that run (results/report/scores.json).",
        "",
    ]
    if limit:
        lines += [
            f"**A quick check, not the report**: only the first {limit} shapes of each category were "
            "scored (`--limit`).",
            "",
        ]
    lines += [
        f"How the model rigs: best of {settings.get('samples', '?')} skeletons per shape by the model's own score, "
        f"as `rig` keeps, at temperature {settings.get('temperature', '?')} (joint pointer "
        f"{settings.get('pointer_temperature') if settings.get('pointer_temperature') is not None else 'the same'}), "
        f"{settings.get('sampling_steps', '?')} diffusion sampling steps per joint, seed {settings.get('seed', '?')} "
        f"(the model's generation settings: {_settings(generation)}). Everything is `rig-lightning evaluate` on one shard per "
        "category; the baselines are scored on the same examples by the same metric classes.",
        "",
        "Metrics (docs/metrics.md): frame of longest bounding-box side 1, distances unscaled (papers print them "
        "x 100). IoU, precision and recall match joints within each GT joint's feature size; CD-J2J, CD-J2B and "
        "CD-B2B are chamfer distances between joints and bones. Connectivity accuracy is scored on the GT joints "
        "(the model, or a baseline, only chooses each joint's parent); skin avg L1 is the mean per-vertex L1 "
        "error of the weights over the GT skeleton on the asset's own mesh vertices (predictions sparsified at "
        "0.5 x a vertex's largest weight). The **all** rows average over all shapes of the set (each category "
        "weighted by its shapes).",
        "",
        "Baselines: *random surface points* are as many of the shape's input points as it has GT joints, joined "
        "by a random tree (each joint's parent drawn among the joints before it); its connectivity column is "
        "that random tree over the GT joints. The *minimum spanning tree* joins the GT joints by least total "
        "bone length, rooted at the GT root. *Nearest bone* gives each vertex weight 1 on the joint of its "
        "nearest bone segment; the synthetic ground truth blends these distances softly over all the bones "
        "about as near (data_tools/synth/skinning.py), so no one-hot rule scores well on it: most of "
        "nearest bone's L1 there is what even weight 1 on the GT's own heaviest joint scores "
        "(reports/skin_baseline_check.py measures both). *Bone heat* is Blender's automatic weights "
        "(`parent_set(type='ARMATURE_AUTO')`, "
        f"{source.get('bone_heat') or 'bpy not installed'}) on the GT skeleton, one Blender bone per GT bone plus "
        "one past each leaf joint; vertices it leaves unweighted count as wholly wrong (L1 1) and are listed "
        "below.",
        "",
        "## The model against the targets and the baselines",
        "",
        "Targets: on synthetic shapes, about the paper's figures for its method (DOI 10.1145/3731149: IoU "
        "0.77, CD-J2J 0.034, connectivity accuracy 0.965) and a skinning L1 below its 0.43, so that a model "
        "meeting them rigs as well as the method it implements; on real assets, what a model trained on "
        "few real rigs must reach to be useful (IoU 0.45, CD-J2J 0.06, skinning L1 0.60).",
        "",
        *_table(["metric", *(c for name in sets for c in (name, "target", "met"))], target_rows(sets)),
        "",
        *_table(
            ["check", *(c for name in sets for c in (f"{name}: model / baseline", "beaten"))],
            baseline_rows(sets),
        ),
        "",
        *missed_section(sets, curve),
        *sections,
    ]
    for name, data in sets.items():
        lines += set_section(name, data)
    if gallery:
        lines += [
            "## Gallery",
            "",
            f"{len(gallery_titles)} real test meshes rigged by the model as `rig` rigs them (`rig_lightning.rig_mesh`, "
            "seed 0), the model's skeleton red, the ground truth green, over the mesh's vertices (title: "
            "model joints / GT joints): " + "; ".join(gallery_titles) + ".",
            "",
            f"![real meshes rigged by the model]({gallery})",
            "",
        ]
    return "\n".join(lines) + "\n"
