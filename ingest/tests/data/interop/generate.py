"""Regenerate the interop fixtures: MCAP files written by the official Python `mcap` and
`mcap-ros2-support` packages, and a CSV as a spreadsheet exports it.

    pip install mcap==1.6.0 mcap-ros2-support==0.6.0
    python3 generate.py

Writes, beside this script:
- py_chunked_zstd.mcap, py_chunked_lz4.mcap, py_chunked_none.mcap, py_unchunked.mcap,
  py_no_summary.mcap: 50 samples at 1 kHz of /torque_command (std_msgs/msg/Float64),
  /joint_states (sensor_msgs/msg/JointState), /tip_wrench (geometry_msgs/msg/WrenchStamped) and
  /link_strain (std_msgs/msg/Float64), with a `flexarm.run` metadata record; the stamped topics
  carry header stamps 200 us after their log time.
- spreadsheet.csv: UTF-8 BOM, quoted header, CRLF line ends, no newline at the end.
- expected.json: the values written, for the Rust test to compare against.
"""
import csv
import io
import json
import math
import os

from mcap.writer import CompressionType, IndexType, Writer
from mcap.well_known import SchemaEncoding, MessageEncoding
from mcap_ros2._dynamic import serialize_dynamic

HERE = os.path.dirname(os.path.abspath(__file__))
N = 50
START = 1_765_000_000_000_000_000

SEP = "=" * 80 + "\n"
TIME = "MSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec\n"
HEADER = "MSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id\n"
DEFS = {
    "std_msgs/msg/Float64": "float64 data\n",
    "sensor_msgs/msg/JointState": "std_msgs/Header header\nstring[] name\nfloat64[] position\n"
    "float64[] velocity\nfloat64[] effort\n" + SEP + HEADER + SEP + TIME,
    "geometry_msgs/msg/WrenchStamped": "std_msgs/Header header\ngeometry_msgs/Wrench wrench\n"
    + SEP + HEADER + SEP + TIME + SEP
    + "MSG: geometry_msgs/Wrench\ngeometry_msgs/Vector3 force\ngeometry_msgs/Vector3 torque\n"
    + SEP + "MSG: geometry_msgs/Vector3\nfloat64 x\nfloat64 y\nfloat64 z\n",
}


def values():
    tau = [0.5 * math.sin(0.3 * i) for i in range(N)]
    theta = [0.01 * i - 0.2 for i in range(N)]
    theta_dot = [math.cos(0.2 * i) for i in range(N)]
    force = [1.0 + 0.25 * math.sin(0.7 * i) for i in range(N)]
    strain = [1e-5 * (i % 7) for i in range(N)]
    return dict(tau_cmd=tau, theta=theta, theta_dot=theta_dot, force=force, strain=strain)


def stamp(ns):
    return {"sec": ns // 1_000_000_000, "nanosec": ns % 1_000_000_000}


def write_mcap(name, **opts):
    v = values()
    with open(os.path.join(HERE, name), "wb") as f:
        w = Writer(f, **opts)
        w.start(profile="ros2", library="python mcap fixtures")
        encoders, channels = {}, {}
        for topic, ty in [
            ("/torque_command", "std_msgs/msg/Float64"),
            ("/joint_states", "sensor_msgs/msg/JointState"),
            ("/tip_wrench", "geometry_msgs/msg/WrenchStamped"),
            ("/link_strain", "std_msgs/msg/Float64"),
        ]:
            sid = w.register_schema(ty, SchemaEncoding.ROS2, DEFS[ty].encode())
            channels[topic] = w.register_channel(topic, MessageEncoding.CDR, sid)
            encoders[topic] = serialize_dynamic(ty, DEFS[ty])[ty]
        w.add_metadata("flexarm.run", {"run_id": "py-" + name[:-5], "experiment": "free_random",
                                        "rig": "paper", "contact": "false"})
        for i in range(N):
            log = START + i * 1_000_000
            hdr = {"stamp": stamp(log + 200_000), "frame_id": "base"}
            msgs = [
                ("/torque_command", {"data": v["tau_cmd"][i]}),
                ("/joint_states", {"header": hdr, "name": ["hub"], "position": [v["theta"][i]],
                                   "velocity": [v["theta_dot"][i]], "effort": []}),
                ("/tip_wrench", {"header": hdr, "wrench": {"force": {"x": v["force"][i], "y": 0.0, "z": 0.0},
                                                           "torque": {"x": 0.0, "y": 0.0, "z": 0.0}}}),
                ("/link_strain", {"data": v["strain"][i]}),
            ]
            for topic, m in msgs:
                w.add_message(channels[topic], log_time=log, publish_time=log, sequence=i,
                              data=encoders[topic](m))
        w.finish()


def write_spreadsheet():
    v = values()
    buf = io.StringIO()
    cw = csv.writer(buf, quoting=csv.QUOTE_NONNUMERIC, lineterminator="\r\n")
    cw.writerow(["t", "tau_cmd", "theta", "force"])
    for i in range(N):
        cw.writerow([i / 1000.0, v["tau_cmd"][i], v["theta"][i], v["force"][i]])
    text = buf.getvalue().rstrip("\r\n")
    with open(os.path.join(HERE, "spreadsheet.csv"), "wb") as f:
        f.write(b"\xef\xbb\xbf" + text.encode())


if __name__ == "__main__":
    write_mcap("py_chunked_zstd.mcap", compression=CompressionType.ZSTD, chunk_size=1024)
    write_mcap("py_chunked_lz4.mcap", compression=CompressionType.LZ4, chunk_size=1024)
    write_mcap("py_chunked_none.mcap", compression=CompressionType.NONE, chunk_size=1024)
    write_mcap("py_unchunked.mcap", compression=CompressionType.NONE, use_chunking=False)
    write_mcap("py_no_summary.mcap", compression=CompressionType.ZSTD, chunk_size=1024,
               index_types=IndexType.NONE, repeat_channels=False, repeat_schemas=False,
               use_statistics=False, use_summary_offsets=False)
    write_spreadsheet()
    with open(os.path.join(HERE, "expected.json"), "w") as f:
        json.dump({"n": N, "start_ns": START, "stamp_offset_ns": 200_000, **values()}, f)
