//! Human bodies: skeleton, skinned mesh, body-part labels, poses.
