use bodyscan_sim::bvh::{BuildQuality, MeshBvh, RefitBvh};
use bodyscan_sim::geometry::Ray;
use bodyscan_sim::human::*;
use glam::Vec3;
use std::sync::Arc;
use std::time::Instant;
fn main() {
    let body = ProceduralBody::build(&Phenotype::average(Sex::Male)).unwrap();
    let refit = Arc::new(RefitBvh::build(&body.positions, &body.triangles));
    let sk = body.pose_skeleton(&standing_pose());
    let mut out = Vec::new();
    body.skin_into(
        &sk,
        &glam::Affine3A::from_translation(Vec3::new(5.0, 0.0, 0.0)),
        &mut out,
    );
    let posed = refit.fit(&out);
    let direct = MeshBvh::build(&out, &body.triangles, BuildQuality::High);
    // rays from origin at 1.35 m through the body's box
    let mut rays = Vec::new();
    for i in 0..200 {
        for j in 0..100 {
            let y = -0.5 + i as f32 / 200.0;
            let z = 0.0 + 1.9 * j as f32 / 100.0;
            let d = (Vec3::new(5.0, y, z) - Vec3::new(0.0, 0.0, 1.35)).normalize();
            rays.push(Ray::new(Vec3::new(0.0, 0.0, 1.35), d, 100.0));
        }
    }
    for (name, f) in [("refit", 0), ("direct", 1)] {
        let t0 = Instant::now();
        let mut hits = 0;
        for _ in 0..10 {
            for r in &rays {
                let h = if f == 0 {
                    posed.cast(r).map(|h| h.t)
                } else {
                    direct.cast(r).map(|h| h.t)
                };
                hits += h.is_some() as u32;
            }
        }
        let dt = t0.elapsed().as_secs_f64() / (10 * rays.len()) as f64;
        println!(
            "{name}: {:.0} ns/ray, hit fraction {:.2}",
            dt * 1e9,
            hits as f64 / (10 * rays.len()) as f64
        );
    }
}
