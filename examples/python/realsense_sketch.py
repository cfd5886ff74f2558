"""A sketch: the tracking loop on an Intel RealSense depth stream.

NOT RUN IN CI and not tested: it needs a camera and `pyrealsense2`
(pip install pyrealsense2). It shows how the streaming Tracker fits a live
loop; the boxes and their initial poses must come from you (there is no
box detector yet): measure the boxes, place them where the script says,
or take the poses from another system.
"""

import numpy as np
import pyrealsense2 as rs

import cpf_tracker as ct

# The boxes (full edge lengths, metres) and their camera-from-box poses at
# the first frame: tx, ty, tz, qx, qy, qz, qw (OpenCV camera frame).
BOXES = [ct.Box((0.10, 0.15, 0.20), name="cereal")]
INITIAL_POSES = np.array([[0.0, 0.05, 0.9, 0.0, 0.0, 0.0, 1.0]])

pipeline = rs.pipeline()
config = rs.config()
config.enable_stream(rs.stream.depth, 640, 480, rs.format.z16, 30)
profile = pipeline.start(config)
depth_scale = profile.get_device().first_depth_sensor().get_depth_scale()  # metres per unit
intr = profile.get_stream(rs.stream.depth).as_video_stream_profile().get_intrinsics()
camera = ct.Camera(intr.width, intr.height, intr.fx, intr.fy, intr.ppx, intr.ppy)

tracker = ct.Tracker(camera, boxes=BOXES, initial_poses=INITIAL_POSES, evals=2000)
try:
    while True:
        frames = pipeline.wait_for_frames()
        depth = frames.get_depth_frame()
        image = np.asanyarray(depth.get_data())  # (H, W) uint16, 0 = no reading
        est = tracker.step(image, depth.get_timestamp() / 1e3, depth_scale=depth_scale)
        for box, pose, conf, lost in zip(BOXES, est.poses, est.confidence, est.lost):
            state = "LOST" if lost else f"confidence {conf:.2f}"
            print(f"frame {est.frame}: {box.name} at {pose[:3].round(3)} m ({state})")
finally:
    pipeline.stop()
