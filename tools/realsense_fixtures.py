#!/usr/bin/env python3
"""Regenerates the RealSense recording fixtures in drivers/tests/fixtures/realsense/.

The recordings are written by librealsense itself (its `software_device` and `recorder`), from
synthetic depth frames whose every pixel this script knows. Each recording gets a JSON sidecar
with the values the Rust tests compare against: frame count, image size, intrinsics, depth unit,
frame numbers, timestamps, sample pixels and pixel checksums. After writing, the script plays the
recording back through librealsense and checks that the SDK reads the same pixels and timestamps
(so the sidecar holds what the SDK itself sees in the file).

Which files are written depends on the pyrealsense2 release that runs the script:

* 2.55.x (the last ROS1 writer) writes `d435_sdk255_lz4.bag` (LZ4 chunks, 5 frames) and
  `d435_sdk255_none.bag` (uncompressed chunks, 1 frame, depth on sensor 1 behind a small colour
  sensor 0).
* 2.57 and later (ROS2 writer) writes `d435_sdk259_png.db3` (compressedDepth PNG, 5 frames) and
  `d435_sdk259_raw.db3` (raw sensor_msgs/msg/Image, 1 frame, depth on sensor 1).

How to run (Debian 12 needs `apt-get install libusb-1.0-0` for the wheel to load):

    python3 -m venv /tmp/rs255 && /tmp/rs255/bin/pip install pyrealsense2==2.55.1.6486 numpy
    /tmp/rs255/bin/python tools/realsense_fixtures.py

    python3 -m venv /tmp/rs259 && /tmp/rs259/bin/pip install pyrealsense2==2.59.1.11053 numpy
    /tmp/rs259/bin/python tools/realsense_fixtures.py

The scene (camera frame: x right, y down, z forward, metres): a tilted plane through
(0, 0, 0.40) m with normal (0.20, -0.40, -1) and a sphere of radius 40 mm whose centre moves 10 mm
to the right per frame from (-0.03, 0.01, 0.25) m; a 12 px no-depth band on the left edge like
the D435's stereo shadow; a 6x6 px no-depth hole. Depth unit 0.001 m, D435 intrinsics from
shared/reference/facts.md.
"""

import json
import math
import os
import sys
import time
from importlib.metadata import version

import numpy as np
import pyrealsense2 as rs

SDK_VERSION = version("pyrealsense2")
WIDTH_PX = 424
HEIGHT_PX = 240
FPS_HZ = 90
# One D435i at 424x240 (shared/reference/facts.md, librealsense issue #3474).
FX_PX = 211.403
FY_PX = 211.403
PPX_PX = 212.560
PPY_PX = 117.725
DEPTH_UNIT_M = 0.001
# First frame's device timestamp and frame number (arbitrary, non-trivial values).
FIRST_TIMESTAMP_MS = 1234.5
FIRST_FRAME_NUMBER = 1000
SHADOW_BAND_PX = 12
HOLE = (300, 40, 6)  # u, v, size of a square no-depth hole

PLANE_POINT_M = np.array([0.0, 0.0, 0.40])
PLANE_NORMAL = np.array([0.20, -0.40, -1.0])
SPHERE_START_M = np.array([-0.03, 0.01, 0.25])
SPHERE_STEP_M = np.array([0.01, 0.0, 0.0])
SPHERE_RADIUS_M = 0.04

SAMPLE_PIXELS = [(0, 0), (5, 120), (SHADOW_BAND_PX, 0), (212, 118), (150, 120), (400, 20), (423, 239),
                 (300, 40), (100, 200)]

OUT_DIR = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "drivers", "tests", "fixtures",
                       "realsense")


def synthetic_depth(frame_i):
    """Z16 counts of frame `frame_i` (row-major, uint16)."""
    u, v = np.meshgrid(np.arange(WIDTH_PX, dtype=np.float64), np.arange(HEIGHT_PX, dtype=np.float64))
    rays = np.stack([(u - PPX_PX) / FX_PX, (v - PPY_PX) / FY_PX, np.ones_like(u)], axis=-1)
    n = PLANE_NORMAL / np.linalg.norm(PLANE_NORMAL)
    z = (n @ PLANE_POINT_M) / (rays @ n)  # rays have z = 1, so the ray parameter is the depth
    c = SPHERE_START_M + frame_i * SPHERE_STEP_M
    # |t r - c|^2 = R^2  ->  t^2 (r.r) - 2 t (r.c) + c.c - R^2 = 0, nearest root.
    a = np.einsum("ijk,ijk->ij", rays, rays)
    b = rays @ c
    disc = b * b - a * (c @ c - SPHERE_RADIUS_M ** 2)
    hit = disc >= 0
    t_sphere = np.where(hit, (b - np.sqrt(np.where(hit, disc, 0.0))) / a, np.inf)
    z = np.where(hit & (t_sphere < z), t_sphere, z)
    counts = np.round(z / DEPTH_UNIT_M)
    counts = np.where((counts > 0) & (counts < 65535), counts, 0).astype(np.uint16)
    counts[:, :SHADOW_BAND_PX] = 0
    hu, hv, hs = HOLE
    counts[hv:hv + hs, hu:hu + hs] = 0
    return counts


def timestamp_ms(frame_i):
    return FIRST_TIMESTAMP_MS + frame_i * 1000.0 / FPS_HZ


def checksums(counts):
    flat = counts.astype(np.uint64).ravel()
    weights = np.arange(1, flat.size + 1, dtype=np.uint64)
    return int(flat.sum()), int((flat * weights).sum()), int(np.count_nonzero(flat))


def depth_intrinsics():
    k = rs.intrinsics()
    k.width, k.height = WIDTH_PX, HEIGHT_PX
    k.fx, k.fy, k.ppx, k.ppy = FX_PX, FY_PX, PPX_PX, PPY_PX
    k.model = rs.distortion.brown_conrady
    k.coeffs = [0.0] * 5
    return k


def record(path, frame_count, compress, with_colour_sensor):
    """Records `frame_count` synthetic frames to `path` through librealsense's recorder."""
    if os.path.exists(path):
        os.remove(path)
    dev = rs.software_device()
    dev.register_info(rs.camera_info.name, "Intel RealSense D435 (Dorsal synthetic)")
    dev.register_info(rs.camera_info.serial_number, "000000000435")
    colour = None
    if with_colour_sensor:
        colour_sensor = dev.add_sensor("RGB Camera")
        ck = rs.intrinsics()
        ck.width, ck.height, ck.fx, ck.fy, ck.ppx, ck.ppy = 16, 8, 10.0, 10.0, 8.0, 4.0
        ck.model, ck.coeffs = rs.distortion.none, [0.0] * 5
        cs = rs.video_stream()
        cs.type, cs.index, cs.uid = rs.stream.color, 0, 1
        cs.width, cs.height, cs.fps, cs.bpp, cs.fmt, cs.intrinsics = 16, 8, FPS_HZ, 3, rs.format.rgb8, ck
        colour = (colour_sensor, colour_sensor.add_video_stream(cs).as_video_stream_profile())
    depth_sensor = dev.add_sensor("Stereo Module")
    vs = rs.video_stream()
    vs.type, vs.index, vs.uid = rs.stream.depth, 0, 0
    vs.width, vs.height, vs.fps, vs.bpp, vs.fmt = WIDTH_PX, HEIGHT_PX, FPS_HZ, 2, rs.format.z16
    vs.intrinsics = depth_intrinsics()
    profile = depth_sensor.add_video_stream(vs).as_video_stream_profile()
    depth_sensor.add_read_only_option(rs.option.depth_units, DEPTH_UNIT_M)

    recorder = rs.recorder(path, dev, compress)
    sink = rs.frame_queue(64)
    depth_sensor.open(profile)
    depth_sensor.start(sink)
    if colour is not None:
        colour[0].open(colour[1])
        colour[0].start(sink)
    frames = []
    for i in range(frame_count):
        counts = synthetic_depth(i)
        f = rs.software_video_frame()
        f.pixels = counts.tobytes()
        f.bpp, f.stride = 2, WIDTH_PX * 2
        f.timestamp = timestamp_ms(i)
        f.domain = rs.timestamp_domain.hardware_clock
        f.frame_number = FIRST_FRAME_NUMBER + i
        f.profile = profile
        depth_sensor.on_video_frame(f)
        if colour is not None:
            c = rs.software_video_frame()
            c.pixels = bytes([i & 0xFF]) * (16 * 8 * 3)
            c.bpp, c.stride = 3, 16 * 3
            c.timestamp, c.domain, c.frame_number = timestamp_ms(i), rs.timestamp_domain.hardware_clock, i
            c.profile = colour[1]
            colour[0].on_video_frame(c)
        frames.append(counts)
        time.sleep(0.05)
    time.sleep(0.3)
    depth_sensor.stop()
    depth_sensor.close()
    if colour is not None:
        colour[0].stop()
        colour[0].close()
    recorder.pause()
    del recorder
    return frames


def play_back(path):
    """Reads the depth frames of `path` through librealsense: (frame number, timestamp ms, counts)."""
    ctx = rs.context()
    dev = ctx.load_device(path)
    dev.as_playback().set_real_time(False)
    sensor = next(s for s in dev.query_sensors()
                  if any(p.stream_type() == rs.stream.depth for p in s.get_stream_profiles()))
    profile = next(p for p in sensor.get_stream_profiles() if p.stream_type() == rs.stream.depth)
    vp = profile.as_video_stream_profile()
    k = vp.get_intrinsics()
    units = sensor.get_option(rs.option.depth_units)
    queue = rs.frame_queue(64, True)
    sensor.open(profile)
    sensor.start(queue)
    seen = []
    while True:
        ok, frame = queue.try_wait_for_frame(2000)
        if not ok:
            break
        counts = np.asanyarray(frame.get_data()).copy().reshape(HEIGHT_PX, WIDTH_PX)
        seen.append((frame.get_frame_number(), frame.get_timestamp(), counts))
    sensor.stop()
    sensor.close()
    return (k.fx, k.fy, k.ppx, k.ppy, k.width, k.height), units, seen


def write_fixture(name, frame_count, compress, with_colour_sensor, fmt, layout):
    path = os.path.join(OUT_DIR, name)
    pushed = record(path, frame_count, compress, with_colour_sensor)
    (fx, fy, ppx, ppy, w, h), units, seen = play_back(path)
    if len(seen) != frame_count:
        sys.exit(f"{name}: librealsense plays back {len(seen)} frames, {frame_count} were recorded")
    frames = []
    for i, (number, ts_ms, counts) in enumerate(seen):
        if not np.array_equal(counts, pushed[i]):
            sys.exit(f"{name}: frame {i} reads back different pixels")
        if number != FIRST_FRAME_NUMBER + i or abs(ts_ms - timestamp_ms(i)) > 1e-6:
            sys.exit(f"{name}: frame {i} reads back number {number}, timestamp {ts_ms} ms")
        total, weighted, nonzero = checksums(counts)
        frames.append({
            "frame_number": number,
            "timestamp_ms": ts_ms,
            "timestamp_ns": int(round(ts_ms * 1e6)),
            "sum": total,
            "weighted_sum": weighted,
            "nonzero_count": nonzero,
            "samples": [[u, v, int(counts[v, u])] for (u, v) in SAMPLE_PIXELS],
        })
    sidecar = {
        "file": name,
        "written_by": f"pyrealsense2 {SDK_VERSION}",
        "format": fmt,
        "layout": layout,
        "depth_topic_sensor": 1 if with_colour_sensor else 0,
        "depth_topic_stream": 0,
        "frame_count": frame_count,
        "width_px": w,
        "height_px": h,
        "fx_px": fx,
        "fy_px": fy,
        "ppx_px": ppx,
        "ppy_px": ppy,
        "depth_unit_m": units,
        "checksum_note": "sum = sum of counts; weighted_sum = sum of (row-major index + 1) * count",
        "frames": frames,
    }
    with open(path[: path.rfind(".")] + ".json", "w") as f:
        json.dump(sidecar, f, indent=1)
        f.write("\n")
    print(f"{name}: {os.path.getsize(path)} bytes, {frame_count} frames")


def main():
    os.makedirs(OUT_DIR, exist_ok=True)
    major, minor = (int(x) for x in SDK_VERSION.split(".")[:2])
    if (major, minor) < (2, 57):
        write_fixture("d435_sdk255_lz4.bag", 5, True, False, "ros1-bag", "lz4 chunks")
        write_fixture("d435_sdk255_none.bag", 1, False, True, "ros1-bag", "uncompressed chunks")
    else:
        write_fixture("d435_sdk259_png.db3", 5, True, False, "ros2-db3", "compressedDepth png")
        write_fixture("d435_sdk259_raw.db3", 1, False, True, "ros2-db3", "raw image")


if __name__ == "__main__":
    main()
