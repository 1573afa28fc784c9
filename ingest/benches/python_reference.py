"""Python reference timings for benches/ingest.rs, on the same files.

    pip install mcap==1.6.0 mcap-ros2-support==0.6.0 pyarrow
    python3 benches/python_reference.py RUN.mcap RUN.csv

MCAP: the official `mcap-ros2-support` reader decodes every message and the values flexarm
uses are pulled out (data, position[0], velocity[0], wrench.force.x). CSV: `pyarrow.csv`
reads the same file (its `# key: value` metadata lines skipped with skip_rows, since pyarrow
has no comment option). Prints {"mcap_s": median, "csv_s": median} as JSON.
"""
import json
import statistics
import sys
import time

import pyarrow.csv as pacsv
from mcap_ros2.reader import read_ros2_messages


def read_mcap(path):
    cols = {}
    for m in read_ros2_messages(path):
        msg = m.ros_msg
        topic = m.channel.topic
        if topic == "/joint_states":
            v = (msg.position[0], msg.velocity[0], msg.header.stamp.sec, msg.header.stamp.nanosec)
        elif topic == "/tip_wrench":
            v = (msg.wrench.force.x, msg.header.stamp.sec, msg.header.stamp.nanosec)
        else:
            v = (msg.data, m.log_time_ns)
        cols.setdefault(topic, []).append(v)
    return sum(len(v) for v in cols.values())


def read_csv(path):
    with open(path, "rb") as f:
        skip = 0
        for line in f:
            if not line.startswith(b"#"):
                break
            skip += 1
    return pacsv.read_csv(path, read_options=pacsv.ReadOptions(skip_rows=skip)).num_rows


def median(f, n):
    ts = []
    for _ in range(n):
        t = time.perf_counter()
        f()
        ts.append(time.perf_counter() - t)
    return statistics.median(ts)


if __name__ == "__main__":
    mcap_path, csv_path = sys.argv[1], sys.argv[2]
    assert read_mcap(mcap_path) == 4 * 60000
    assert read_csv(csv_path) == 60000
    print(json.dumps({"mcap_s": median(lambda: read_mcap(mcap_path), 3),
                      "csv_s": median(lambda: read_csv(csv_path), 15)}))
