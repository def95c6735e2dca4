//! Run time against error for volume rendering (`voxflow bench volume`).
