"""`rig-data packages` (data_tools/real): C4Group unpacking, categories, keys, and a whole build
from two packages staged on disk (no registry is asked)."""

import gzip
import hashlib
import json
import struct

import numpy as np
import pytest

from data_tools.convert import FilterRules
from data_tools.real import build
from data_tools.real.c4group import GroupError, unpack_group
from data_tools.real.catalogue import PACKAGES, Package
from data_tools.real.fetch import PackageError, Staged
from tests.io.test_pmd import CHAIN_XML, pmd_bytes

# ---------------------------------------------------------------------------------------------
# C4Group


def scramble(header: bytes) -> bytes:
    data = bytearray(header)
    for i in range(0, len(data) - 2, 3):
        data[i], data[i + 2] = data[i + 2], data[i]
    return bytes(byte ^ 0xED for byte in data)


def group_bytes(entries: list[tuple[str, bytes, bool]], packed: bool) -> bytes:
    """A C4Group of (name, data, is_child_group) entries."""
    header = b"RedWolf Design GrpFolder".ljust(36, b"\0") + struct.pack("<i", len(entries))
    table, blobs = b"", b""
    for name, data, child in entries:
        table += name.encode().ljust(260, b"\0") + struct.pack("<5i", 0, int(child), len(data), 0, len(blobs))
        table += b"\0" * 36
        blobs += data
    raw = scramble(header.ljust(204, b"\0")) + table + blobs
    if not packed:
        return raw
    zipped = gzip.compress(raw)
    return b"\x1e\x8c" + zipped[2:]


def test_c4group_unpacks_child_groups_and_filters_suffixes(tmp_path):
    inner = group_bytes([("Graphics.mesh", b"mesh bytes", False), ("Sound.ogg", b"noise", False)], False)
    path = tmp_path / "Objects.ocd"
    path.write_bytes(group_bytes([("Clonk.ocd", inner, True), ("Clonk.skeleton", b"bones", False)], True))
    written = unpack_group(path, tmp_path / "out", (".mesh", ".skeleton"))
    assert sorted(p.relative_to(tmp_path / "out").as_posix() for p in written) == [
        "Clonk.ocd/Graphics.mesh",
        "Clonk.skeleton",
    ]
    assert (tmp_path / "out" / "Clonk.ocd" / "Graphics.mesh").read_bytes() == b"mesh bytes"


def test_c4group_errors_name_the_file(tmp_path):
    path = tmp_path / "Bad.ocd"
    path.write_bytes(b"\x1e\x8c" + b"not gzip at all")
    with pytest.raises(GroupError, match="Bad.ocd: not a readable packed C4Group"):
        unpack_group(path, tmp_path / "out")
    path.write_bytes(group_bytes([("../escape", b"x", False)], packed=False))
    with pytest.raises(GroupError, match="unsafe name"):
        unpack_group(path, tmp_path / "out")


# ---------------------------------------------------------------------------------------------
# Catalogue rules


def test_catalogue_categories_keys_and_splits():
    zero_ad = next(p for p in PACKAGES if p.name == "0ad-data")
    assert build.category_of(zero_ad, "x/art/meshes/skeletal/new/m_tunic_long.dae.cached.pmd") == "humanoid"
    assert build.category_of(zero_ad, "x/art/meshes/skeletal/seagull.dae.cached.pmd") == "avian"
    assert build.category_of(zero_ad, "x/art/meshes/skeletal/horse.dae.cached.pmd") == "quadruped"
    taken = set()
    assert build.asset_key(zero_ad, "a/b/c/horse.dae.cached.pmd", taken) == "0ad-data__a_b_c_horse"
    assert build.asset_key(zero_ad, "a/b/c/horse.x.pmd", taken) == "0ad-data__a_b_c_horse_2"
    splits = {p.split for p in PACKAGES}
    assert splits == {"train", "test"}  # by package, never val
    assert len({p.name for p in PACKAGES}) == len(PACKAGES)


# ---------------------------------------------------------------------------------------------
# A whole build


def box_pmd(height: float = 2.0) -> bytes:
    """A closed box 0.4 x height x 0.4 (8 vertices, 12 triangles) on a 3-bone chain up its axis."""
    vertices = [(x, y, z) for y in (0.0, height) for x in (-0.2, 0.2) for z in (-0.2, 0.2)]
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    faces = [t for a, b, c, d in quads for t in ((a, b, c), (a, c, d))]
    blends = [[(0, 1.0)]] * 4 + [[(1, 0.5), (2, 0.5)]] * 4
    return pmd_bytes(vertices, faces, blends, [(0, height * k / 4, 0) for k in (1, 2, 3)])


def package(name, split, files):
    return Package(
        name=name,
        registry="apt",
        split=split,
        licence=f"licence of {name}",
        licence_file="copyright",
        files=files,
        default_category="quadruped",
        categories=((r"person", "humanoid"),),
    )


def mod_root(root, models: dict[str, bytes]):
    (root / "art" / "skeletons").mkdir(parents=True)
    (root / "art" / "skeletons" / "chain.xml").write_text(CHAIN_XML)
    for name, data in models.items():
        (root / "art" / "meshes" / name).parent.mkdir(parents=True, exist_ok=True)
        (root / "art" / "meshes" / name).write_bytes(data)


def test_build_splits_by_package_and_writes_the_manifest(tmp_path, monkeypatch):
    first, second = tmp_path / "first", tmp_path / "second"
    mod_root(first, {"person.pmd": box_pmd(), "beast.pmd": box_pmd(height=2.5), "odd.nosuchformat": b"?"})
    mod_root(second, {"dog.pmd": box_pmd(), "copy/beast.pmd": (first / "art/meshes/beast.pmd").read_bytes()})
    (first / "copyright").write_text("Files: *\nLicense: licence of first\n")
    packages = [
        package("first", "train", ("art/meshes/*.pmd", "art/meshes/*.nosuchformat")),
        package("second", "test", ("art/meshes/**/*.pmd",)),
        package("missing", "train", ("*.pmd",)),
    ]
    roots = {"first": first, "second": second}

    def fake_stage(pkg, cache):
        if pkg.name not in roots:
            raise PackageError(f"{pkg.name}: apt knows no such package")
        return Staged(pkg, "1.0", roots[pkg.name], roots[pkg.name], "downloaded")

    monkeypatch.setattr(build, "stage", fake_stage)
    out = tmp_path / "out"
    rules = FilterRules(min_vertices=8, min_faces=8)  # the box is 8 vertices and 12 faces
    manifest = build.run_packages(out, tmp_path / "cache", packages, rules=rules)

    files = {(e["package"], e["file"]): e for e in manifest["assets"]}
    person = files[("first", "art/meshes/person.pmd")]
    assert person["status"] == "kept" and person["split"] == "train" and person["category"] == "humanoid"
    assert person["num_joints"] == 3 and person["licence"] == "licence of first"
    assert person["version"] == "1.0"
    assert person["sha256"] == hashlib.sha256((first / "art/meshes/person.pmd").read_bytes()).hexdigest()
    beast = files[("first", "art/meshes/beast.pmd")]
    assert beast["status"] == "kept" and beast["category"] == "quadruped"
    assert files[("first", "art/meshes/odd.nosuchformat")]["reason"] == "unknown format '.nosuchformat'"
    dog = files[("second", "art/meshes/dog.pmd")]  # the same bytes as first's person
    assert dog["status"] == "dropped" and dog["reason"].startswith("duplicate of first/art/meshes/person.pmd")
    assert files[("second", "art/meshes/copy/beast.pmd")]["reason"].startswith("duplicate of first/")

    summaries = {s["package"]: s for s in manifest["packages"]}
    assert summaries["missing"]["status"] == "unavailable"
    assert "no such package" in summaries["missing"]["reason"]
    assert (summaries["first"]["found"], summaries["first"]["kept"]) == (3, 2)
    assert summaries["first"]["licence_file_found"] and not summaries["second"]["licence_file_found"]
    assert summaries["second"]["drop_reasons"] == {"duplicate (the same bytes as an earlier file)": 2}
    assert manifest["splits"] == {"train": 2, "val": 0, "test": 0}
    assert json.loads((out / "manifest.json").read_text()) == manifest
    index = json.loads((out / "index.json").read_text())
    assert index["splits"]["train"]["num_samples"] == 2 and not index["splits"]["test"]["shards"]


def test_written_sample_carries_provenance(tmp_path, monkeypatch):
    import webdataset as wds

    from rig_lightning.io.shards import decode_sample

    root = tmp_path / "pkg"
    mod_root(root, {"person.pmd": box_pmd()})
    monkeypatch.setattr(build, "stage", lambda pkg, cache: Staged(pkg, "2.0", root, root, "installed"))
    build.run_packages(
        tmp_path / "out",
        tmp_path / "cache",
        [package("pkg", "test", ("art/meshes/*.pmd",))],
        rules=FilterRules(min_vertices=8, min_faces=8),
    )
    shard = next((tmp_path / "out").glob("test-*.tar"))
    (sample,) = list(wds.WebDataset(str(shard), shardshuffle=False))
    asset = decode_sample(sample)
    assert asset.key == "pkg__art_meshes_person" and asset.category == "humanoid"
    assert asset.license == "licence of pkg" and asset.source == "pkg/art/meshes/person.pmd"
    assert asset.extra["package_version"] == "2.0"
    np.testing.assert_allclose(np.ptp(asset.vertices, axis=0).max(), 1.0, atol=1e-6)  # metric frame


def test_command_lists_the_catalogue_and_rejects_unknown_packages(tmp_path, capsys):
    from data_tools.__main__ import main

    assert main(["packages", "--list"]) == 0
    listed = capsys.readouterr().out
    assert all(package.name in listed for package in PACKAGES)
    assert main(["packages", "--package", "no-such-package", "--out", str(tmp_path)]) == 2
    assert "unknown package 'no-such-package'" in capsys.readouterr().err
