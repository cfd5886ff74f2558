//! `kinect-sim`: Kinect v1 depth simulator (being written).
