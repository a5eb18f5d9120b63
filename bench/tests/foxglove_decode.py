"""Reads an MCAP recording with Foxglove's reference reader and ROS 2 decoder (the PyPI packages
mcap and mcap-ros2-support, unpacked into .python by .ci/setup) and prints, as JSON, what a
Foxglove or rosbag2 user would see: messages per topic with their schema, and a few decoded
fields of the first message on each topic."""

import json
import sys

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory


def first_fields(msg):
    name = type(msg).__name__
    if name == "String":
        # std_msgs/String has no header: its JSON text.
        return {"data": json.loads(msg.data)}
    fields = {"stamp_ns": msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec,
              "frame_id": msg.header.frame_id}
    if name == "Image":
        fields.update(width=msg.width, height=msg.height, encoding=msg.encoding,
                      step=msg.step, data_len=len(msg.data), data_sum=sum(msg.data[:1000]))
    elif name == "CameraInfo":
        fields.update(k=list(msg.k), p=list(msg.p), d=list(msg.d),
                      distortion_model=msg.distortion_model)
    elif name == "Imu":
        fields.update(w=msg.orientation.w, az=msg.linear_acceleration.z,
                      gx=msg.angular_velocity.x)
    elif name == "PoseStamped":
        fields.update(z=msg.pose.position.z, w=msg.pose.orientation.w)
    elif name == "TwistStamped":
        fields.update(vx=msg.twist.linear.x)
    return fields


def main(path):
    topics = {}
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for schema, channel, message, msg in reader.iter_decoded_messages():
            t = topics.setdefault(channel.topic, {"schema": schema.name, "count": 0})
            t["count"] += 1
            if t["count"] == 1:
                t["first"] = first_fields(msg)
    json.dump(topics, sys.stdout)


if __name__ == "__main__":
    main(sys.argv[1])
