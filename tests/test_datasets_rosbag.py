"""ROS1/ROS2 bag reader (rosbags, no ROS): topics, stamps, GPS, lazy frames, encodings, bad input."""

from types import SimpleNamespace

import numpy as np
import pytest

from layouts import find_targets, frame_index_of, target_positions, write_rosbag
from xpress_slam.datasets import guess_format, open_sequence
from xpress_slam.datasets.config import DatasetConfig
from xpress_slam.datasets import rosbag
from xpress_slam.datasets.rosbag import image_msg_to_u8
from xpress_slam.errors import DataError, FrameReadError


@pytest.mark.parametrize("version,compressed", [(1, False), (2, True), (1, True), (2, False)])
def test_bag_frames_gps_and_orientation(tmp_path, version, compressed):
    name = "run.bag" if version == 1 else "run"
    lay = write_rosbag(tmp_path / name, version=version, compressed=compressed)
    for path in (lay.path, tmp_path):  # the bag itself, or the folder holding it
        assert guess_format(path) == "rosbag"
    seq = open_sequence(lay.path)
    np.testing.assert_array_equal(seq.stamps_ns, lay.stamps_ns)  # header stamps, not the recording time
    assert seq.settings.resolution_m == 2.0 and seq.settings.image_size_px == 128
    assert seq.settings.max_range_m == 128.0 and seq.settings.min_range_m == 10.0
    for i in (3, 0, 2):  # random access
        frame = seq[i]
        np.testing.assert_array_equal(frame.image, lay.images[i])
        assert frame_index_of(frame.image) == i and frame.stamp_ns == lay.stamps_ns[i]
    assert find_targets(seq[1].image) == target_positions(128)
    np.testing.assert_array_equal(seq.gps.stamps_ns, lay.gps_stamps_ns)
    np.testing.assert_allclose(seq.gps.lat_deg, lay.lat_deg)
    assert seq.gps.covariance[0, 0, 0] == 4.0


def test_ros2_mcap_storage(tmp_path):
    lay = write_rosbag(tmp_path / "m", version=2, compressed=True, storage="mcap")
    assert any(p.suffix == ".mcap" for p in lay.path.iterdir())
    seq = open_sequence(tmp_path)
    np.testing.assert_array_equal(seq.stamps_ns, lay.stamps_ns)
    assert frame_index_of(seq[3].image) == 3 and len(seq.gps) == len(lay.gps_stamps_ns)


def test_bag_time_instead_of_header_and_max_frames(tmp_path, monkeypatch):
    lay = write_rosbag(tmp_path / "r.bag", record_delay_ns=50_000_000)
    assert open_sequence(lay.path).stamps_ns[0] == lay.stamps_ns[0]  # header.stamp by default
    monkeypatch.setattr(rosbag, "STAMP_SOURCE", "bag")
    seq = open_sequence(lay.path, DatasetConfig(max_frames=3))
    assert len(seq) == 3
    np.testing.assert_array_equal(seq.stamps_ns, lay.stamps_ns[:3] + 50_000_000)


def test_resolution_is_required(tmp_path):
    lay = write_rosbag(tmp_path / "r.bag", resolution_m=None)
    with pytest.raises(DataError, match="resolution is unknown.*radar.yaml"):
        open_sequence(lay.path)
    assert open_sequence(lay.path, DatasetConfig(resolution_m=0.7)).settings.resolution_m == 0.7


def test_topics_by_option_or_by_type(tmp_path):
    from rosbags.rosbag1 import Writer
    from rosbags.typesys import Stores, get_typestore

    # a bag with two image topics: detection must refuse to guess between them
    lay = write_rosbag(tmp_path / "a" / "r.bag", radar_topic="/cam/a")
    ts = get_typestore(Stores.ROS1_NOETIC)
    two = tmp_path / "b" / "two.bag"
    two.parent.mkdir()
    with Writer(two) as w:
        for topic in ("/cam/a", "/cam/b"):
            c = w.add_connection(topic, "sensor_msgs/msg/Image", typestore=ts)
            for i, img in enumerate(lay.images):
                msg = ts.types["sensor_msgs/msg/Image"](
                    header=ts.types["std_msgs/msg/Header"](seq=0, stamp=ts.types["builtin_interfaces/msg/Time"](
                        sec=1 + i, nanosec=0), frame_id=""), height=128, width=128, encoding="mono8",
                    is_bigendian=0, step=128, data=img.reshape(-1).copy())
                w.write(c, (1 + i) * 10**9, ts.serialize_ros1(msg, "sensor_msgs/msg/Image"))
    cfg = DatasetConfig(resolution_m=1.0)
    with pytest.raises(DataError, match=r"several radar topics \['/cam/a', '/cam/b'\]"):
        open_sequence(two, cfg)
    seq = open_sequence(two, DatasetConfig(resolution_m=1.0, radar_topic="/cam/b"))
    assert seq.metadata["radar_topic"] == "/cam/b" and len(seq) == 4 and seq.gps is None
    with pytest.raises(DataError, match="no topic '/nope'"):
        open_sequence(two, DatasetConfig(resolution_m=1.0, radar_topic="/nope"))


def test_corrupt_compressed_frame_raises_for_its_index_only(tmp_path):
    from rosbags.rosbag2 import Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    path = tmp_path / "bag"
    good = write_rosbag(tmp_path / "ref" / "x", version=2, compressed=True)
    import cv2
    with Writer(path, version=8) as w:
        c = w.add_connection("/radar", "sensor_msgs/msg/CompressedImage", typestore=ts)
        for i, img in enumerate(good.images):
            data = b"garbage" if i == 1 else cv2.imencode(".png", img)[1].tobytes()
            msg = ts.types["sensor_msgs/msg/CompressedImage"](
                header=ts.types["std_msgs/msg/Header"](stamp=ts.types["builtin_interfaces/msg/Time"](
                    sec=100 + i, nanosec=0), frame_id=""), format="png", data=np.frombuffer(data, np.uint8))
            w.write(c, (100 + i) * 10**9, ts.serialize_cdr(msg, "sensor_msgs/msg/CompressedImage"))
    seq = open_sequence(path, DatasetConfig(resolution_m=1.0))
    assert len(seq) == 4
    with pytest.raises(FrameReadError, match=r"/radar#1: radar image is corrupt"):
        seq[1]
    assert frame_index_of(seq[2].image) == 2


def _msg(img, encoding, step=None, big=0, dtype=np.uint8, width=None):
    data = np.ascontiguousarray(img.astype(np.dtype(dtype).newbyteorder(">" if big else "<")))
    raw = data.view(np.uint8).reshape(img.shape[0], -1)
    step = step or raw.shape[1]
    padded = np.zeros((img.shape[0], step), np.uint8)
    padded[:, :raw.shape[1]] = raw
    return SimpleNamespace(encoding=encoding, height=img.shape[0], width=width or img.shape[1], step=step,
                           is_bigendian=big, data=padded.reshape(-1))


def test_image_encodings_strides_and_byte_order():
    img = (np.arange(64 * 64).reshape(64, 64) % 256).astype(np.uint8)
    np.testing.assert_array_equal(image_msg_to_u8(_msg(img, "mono8", step=80), "t"), img)
    wide = img.astype(np.uint16) * 257
    np.testing.assert_array_equal(image_msg_to_u8(_msg(wide, "mono16", big=1, dtype=np.uint16), "t"), img)
    np.testing.assert_array_equal(image_msg_to_u8(_msg(wide, "16UC1", big=0, dtype=np.uint16), "t"), img)
    rgb = np.repeat(img[..., None], 3, axis=2)
    np.testing.assert_array_equal(image_msg_to_u8(_msg(rgb.reshape(64, -1), "rgb8", width=64), "t"), img)
    with pytest.raises(FrameReadError, match="too short"):
        image_msg_to_u8(_msg(img, "mono16", dtype=np.uint8), "t")
    with pytest.raises(FrameReadError, match="unsupported image encoding 'yuv422'"):
        image_msg_to_u8(_msg(img, "yuv422"), "t")
    with pytest.raises(FrameReadError, match="must be square"):
        image_msg_to_u8(_msg(img[:32], "mono8"), "t")


def test_not_a_bag(tmp_path):
    (tmp_path / "x.bag").write_bytes(b"#ROSBAG V2.0\nbroken")
    (tmp_path / "radar.yaml").write_text("resolution_m: 1\n")
    with pytest.raises(DataError, match="x.bag: cannot open the bag"):
        open_sequence(tmp_path / "x.bag")


def test_antenna_turn_from_the_radar_yaml_beside_the_bag(tmp_path):
    lay = write_rosbag(tmp_path / "run.bag")
    (tmp_path / "radar.yaml").write_text("resolution_m: 2.0\nrotation_rpm: 40\nstamp_moment: end\n")
    s = open_sequence(lay.path).settings
    assert (s.rotation_period_s, s.rotation_direction, s.stamp_moment) == (1.5, "clockwise", "end")
