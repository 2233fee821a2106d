//! Point-cloud and recording file formats.
