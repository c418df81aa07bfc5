//! The cells' cameras live, for `fuse --zenoh-connect … --rerun`: each cell's `/<cell>/camera_info`
//! and its `/tf_static`, both latched (late-joining subscribers, as rmw_zenoh's transient-local
//! ones). Every cell publishes its camera as `deskrange_world → deskrange_camera_optical` on the
//! one `/tf_static`, so a pose is told to its cell by its publisher: rmw_zenoh's attachment carries
//! the publisher's GID, the XXH3-128 of its liveliness token, whose node is the cell's
//! (`deskrange_<cell>`): the ROS graph's tokens map each GID to its cell. And each cell's frames,
//! `/<cell>/image_raw/compressed` (a cell run with `--zenoh-images`), the newest one per cell kept
//! until it is taken (a viewer behind skips frames, it never queues them).

use std::collections::{BTreeMap, HashMap};
use std::sync::{Arc, Mutex, PoisonError};

use crate::fuse::cameras::{
    CellCamera, CellImage, Pinhole, camera_pose_of_tf, image_of_compressed, pinhole_of_camera_info,
};
use crate::sinks::rmw_zenoh::{GID_LEN, gid_of_token, publisher_of_token};
use crate::sinks::zenoh_pub::{ZenohError, ZenohPublisher};
use crate::solver::transform::RigidTransform;

#[derive(Debug, Default)]
struct Seen {
    /// Each `/tf_static` publisher's cell, from its token.
    cells_by_gid: HashMap<[u8; GID_LEN], String>,
    /// `/tf_static` poses whose publisher is not known yet, by GID.
    unplaced: HashMap<[u8; GID_LEN], RigidTransform>,
    poses: BTreeMap<String, RigidTransform>,
    pinholes: BTreeMap<String, Pinhole>,
    /// What was last handed out per cell.
    given: BTreeMap<String, CellCamera>,
    /// Each cell's newest frame not taken yet.
    images: BTreeMap<String, CellImage>,
    /// Frames replaced by a newer one before they were taken.
    images_skipped: u64,
}

impl Seen {
    fn place(&mut self, gid: [u8; GID_LEN], pose: RigidTransform) {
        match self.cells_by_gid.get(&gid) {
            Some(cell) => {
                self.poses.insert(cell.clone(), pose);
            }
            None => {
                self.unplaced.insert(gid, pose);
            }
        }
    }
}

/// The cells' cameras as they come; the subscriptions last as long as it does.
pub struct CameraWatch {
    seen: Arc<Mutex<Seen>>,
    _tokens: zenoh::pubsub::Subscriber<()>,
    _latched: Vec<zenoh_ext::AdvancedSubscriber<()>>,
    _images: Vec<zenoh::pubsub::Subscriber<()>>,
}

impl std::fmt::Debug for CameraWatch {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("CameraWatch").finish_non_exhaustive()
    }
}

fn gid_of_attachment(attachment: Option<&[u8]>) -> Option<[u8; GID_LEN]> {
    let a = attachment?;
    let gid = a.get(a.len().checked_sub(GID_LEN)?..)?;
    gid.try_into().ok()
}

impl CameraWatch {
    /// Watch `cells` (their nodes `deskrange_<cell>`) on `publisher`'s session, ROS domain
    /// `domain`, and their frames too.
    ///
    /// # Errors
    /// Zenoh refusing a subscription.
    pub fn start(
        publisher: &ZenohPublisher,
        domain: u32,
        cells: &[String],
    ) -> Result<Self, ZenohError> {
        let seen: Arc<Mutex<Seen>> = Arc::default();
        let nodes: HashMap<String, String> = cells
            .iter()
            .map(|c| (crate::sinks::zenoh_sink::default_node_name(c), c.clone()))
            .collect();
        let graph = Arc::clone(&seen);
        let tokens = publisher.subscribe_tokens(
            &format!("{}/{domain}/**", crate::sinks::rmw_zenoh::ADMIN_SPACE),
            move |token| {
                let Some((node, topic)) = publisher_of_token(&token) else {
                    return;
                };
                let Some(cell) = nodes.get(&node).filter(|_| topic == "/tf_static") else {
                    return;
                };
                let gid = gid_of_token(&token);
                let mut s = graph.lock().unwrap_or_else(PoisonError::into_inner);
                s.cells_by_gid.insert(gid, cell.clone());
                if let Some(pose) = s.unplaced.remove(&gid) {
                    s.poses.insert(cell.clone(), pose);
                }
            },
        )?;
        let mut latched = Vec::new();
        let poses = Arc::clone(&seen);
        latched.push(publisher.subscribe_latched(
            &format!("{domain}/tf_static/**"),
            move |payload, attachment| {
                if let (Some(pose), Some(gid)) = (
                    camera_pose_of_tf(&payload),
                    gid_of_attachment(attachment.as_deref()),
                ) {
                    poses
                        .lock()
                        .unwrap_or_else(PoisonError::into_inner)
                        .place(gid, pose);
                }
            },
        )?);
        for cell in cells {
            let (infos, name) = (Arc::clone(&seen), cell.clone());
            latched.push(publisher.subscribe_latched(
                &format!("{domain}/{cell}/camera_info/**"),
                move |payload, _| {
                    if let Some(k) = pinhole_of_camera_info(&payload) {
                        infos
                            .lock()
                            .unwrap_or_else(PoisonError::into_inner)
                            .pinholes
                            .insert(name.clone(), k);
                    }
                },
            )?);
        }
        let mut images = Vec::new();
        for cell in cells {
            let (frames, name) = (Arc::clone(&seen), cell.clone());
            images.push(publisher.subscribe(
                &format!("{domain}/{cell}/image_raw/compressed/**"),
                move |payload, _| {
                    if let Some(image) = image_of_compressed(&name, &payload) {
                        let mut s = frames.lock().unwrap_or_else(PoisonError::into_inner);
                        if s.images.insert(name.clone(), image).is_some() {
                            s.images_skipped += 1;
                        }
                    }
                },
            )?);
        }
        Ok(Self {
            seen,
            _tokens: tokens,
            _latched: latched,
            _images: images,
        })
    }

    /// Each cell's newest frame since the last call, and how many frames were skipped so far
    /// (replaced by a newer one before they were taken).
    pub fn take_images(&self) -> (Vec<CellImage>, u64) {
        let mut s = self.seen.lock().unwrap_or_else(PoisonError::into_inner);
        let images = std::mem::take(&mut s.images).into_values().collect();
        (images, s.images_skipped)
    }

    /// The cameras that are new or changed since the last call (a cell's pose or K).
    pub fn take_new(&self) -> Vec<CellCamera> {
        let mut s = self.seen.lock().unwrap_or_else(PoisonError::into_inner);
        let cells: Vec<String> = s.poses.keys().chain(s.pinholes.keys()).cloned().collect();
        let mut out = Vec::new();
        for cell in cells {
            let camera = CellCamera {
                cell: cell.clone(),
                world_from_camera: s.poses.get(&cell).copied(),
                pinhole: s.pinholes.get(&cell).copied(),
            };
            if s.given.get(&cell) != Some(&camera) {
                s.given.insert(cell, camera.clone());
                out.push(camera);
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_gid_is_the_attachments_last_sixteen_bytes() {
        let gid = [7u8; GID_LEN];
        let a = crate::sinks::rmw_zenoh::attachment(3, 1_700_000_000_000_000_000, &gid);
        assert_eq!(gid_of_attachment(Some(&a)), Some(gid));
        assert_eq!(gid_of_attachment(Some(&[1, 2, 3])), None);
        assert_eq!(gid_of_attachment(None), None);
    }
}
