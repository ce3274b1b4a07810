"""The on-disk contract of dtof-studio (``docs/format.md``), in one backend-free package.

Only numpy and zlib are needed, so Blender's bundled Python, the sensor code, the trainer and the
command line all read and write frames through this package and nothing else. OpenCV, when
installed, only speeds up PNG/JPEG decoding (:func:`read_image`); the OpenEXR package, when
installed, only adds EXR compressions the numpy codec does not implement.

Modules: :mod:`~frameio.layout` (paths and frame ids), :mod:`~frameio.atomic` (atomic writes, JSON,
npz), :mod:`~frameio.exr` and :mod:`~frameio.png` (the image codecs), :mod:`~frameio.camera`
(``camera.json``; ``spec.json`` is read and written by ``scenes.spec``), :mod:`~frameio.manifest`
(``manifest.jsonl``), :mod:`~frameio.measurement` (``dtof/<preset>.npz``), :mod:`~frameio.frame`
(loading a frame folder), :mod:`~frameio.depth` (depth files from outside),
:mod:`~frameio.shards` (tar shards), :mod:`~frameio.selection` (the frame-selection syntax),
:mod:`~frameio.locks` (claiming frames among concurrent writers), :mod:`~frameio.confine` (output
paths built from user-given names), :mod:`~frameio.errors` (the user-error types, stdlib only),
:mod:`~frameio.stop` (the one graceful stop on SIGINT/SIGTERM), :mod:`~frameio.command` (what
every command line shares: the one-line parser, argparse types, the one error path),
:mod:`~frameio.lazy` (package names imported on first use: this package's, the trainer's, the studio's).

Names are imported on first use, so ``frameio.selection`` (stdlib only) works where numpy is
missing, and ``import frameio`` costs nothing until a codec is needed.
"""

from __future__ import annotations

from frameio.lazy import lazy_exports

_EXPORTS: dict[str, str] = {
    "append_line": "frameio.atomic",
    "append_record": "frameio.manifest",
    "as_mask": "frameio.png",
    "as_png16": "frameio.png",
    "as_rgb": "frameio.png",
    "atomic_write": "frameio.atomic",
    "atomic_write_bytes": "frameio.atomic",
    "atomic_write_text": "frameio.atomic",
    "Camera": "frameio.camera",
    "camera_from_dict": "frameio.camera",
    "camera_path": "frameio.layout",
    "Claim": "frameio.locks",
    "commit_frame_dir": "frameio.atomic",
    "claim": "frameio.locks",
    "claim_frame": "frameio.locks",
    "ConfigError": "frameio.errors",
    "confined": "frameio.confine",
    "decode_exr": "frameio.exr",
    "decode_exr_channels": "frameio.exr",
    "decode_image": "frameio.png",
    "decode_measurement": "frameio.measurement",
    "decode_netpbm": "frameio.png",
    "decode_npz": "frameio.atomic",
    "decode_png": "frameio.png",
    "DEFAULT_DEPTH_SCALE": "frameio.depth",
    "DEPTH_FORMATS": "frameio.depth",
    "encode_exr": "frameio.exr",
    "encode_png": "frameio.png",
    "ensure_dir": "frameio.atomic",
    "field_path": "frameio.layout",
    "FIELDS": "frameio.layout",
    "Frame": "frameio.frame",
    "frame_dir": "frameio.layout",
    "frame_from_files": "frameio.frame",
    "frame_from_sample": "frameio.shards",
    "frame_index": "frameio.layout",
    "frame_indices": "frameio.selection",
    "folder_mutex": "frameio.locks",
    "frame_lock_path": "frameio.locks",
    "FRAME_NAME": "frameio.layout",
    "frame_name": "frameio.layout",
    "FrameError": "frameio.errors",
    "FrameSelection": "frameio.selection",
    "guess_depth_format": "frameio.depth",
    "is_finished_frame": "frameio.layout",
    "iter_samples": "frameio.shards",
    "list_frames": "frameio.layout",
    "load_frame": "frameio.frame",
    "load_npy": "frameio.atomic",
    "load_npz": "frameio.atomic",
    "manifest_path": "frameio.layout",
    "NATIVE_SENSOR": "frameio.layout",
    "OutputError": "frameio.errors",
    "pack": "frameio.shards",
    "parse_frame_selection": "frameio.selection",
    "pinhole_K": "frameio.camera",
    "probe_writable": "frameio.atomic",
    "run_writes": "frameio.atomic",
    "write_fields": "frameio.frame",
    "read_camera": "frameio.camera",
    "read_depth_file": "frameio.depth",
    "read_exr": "frameio.exr",
    "read_exr_channels": "frameio.exr",
    "read_image": "frameio.png",
    "read_index": "frameio.shards",
    "read_json": "frameio.atomic",
    "read_manifest": "frameio.manifest",
    "read_mask": "frameio.png",
    "read_measurement": "frameio.measurement",
    "read_png16": "frameio.png",
    "read_rgb": "frameio.png",
    "read_sensor_depth": "frameio.measurement",
    "remove_stale_temps": "frameio.atomic",
    "sample_key": "frameio.shards",
    "save_npy": "frameio.atomic",
    "save_npz": "frameio.atomic",
    "scene_dir": "frameio.layout",
    "select_frames": "frameio.layout",
    "sensor_lock_path": "frameio.locks",
    "sensor_path": "frameio.layout",
    "spec_path": "frameio.layout",
    "remove_stale_frame_dirs": "frameio.atomic",
    "stale_temp_dirs": "frameio.layout",
    "temp_frame_dir": "frameio.layout",
    "UserError": "frameio.errors",
    "write_camera": "frameio.camera",
    "write_exr": "frameio.exr",
    "write_json": "frameio.atomic",
    "write_mask": "frameio.png",
    "write_measurement": "frameio.measurement",
    "write_png": "frameio.png",
    "write_png16": "frameio.png",
    "write_rgb": "frameio.png",
    "write_shard": "frameio.shards",
}
"""public name -> the submodule that defines it"""

lazy_exports(globals(), _EXPORTS)


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS))
