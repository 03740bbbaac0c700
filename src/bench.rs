//! `bodyscan bench`: casting speed on the standard benchmark scene, and the dump the Embree peer comparison
//! reads (`world.glb`, `rays.bin`, `hits.bin`, `time.txt`).

use std::io::Write as _;
use std::path::Path;
use std::time::Instant;

use anyhow::Context as _;

use bodyscan_sensors::{LidarCaster, ScanSettings, Sweep};
use bodyscan_sim::time::SimTime;
use bodyscan_sim::world::PosedPerson;

use crate::bodies::BodyFactory;
use crate::setup::{PhysicsCost, Setup};

/// Sweeps timed for the rays/s figure.
const TIMED_SWEEPS: u64 = 10;

/// Prints what simulating `setup`'s crowd cost at set-up (`crowd.motion = "social_force"`): the physics'
/// wall time per simulated second and the real-time factor (simulated seconds per wall-clock second).
pub fn bench_crowd(setup: &Setup) -> anyhow::Result<()> {
    if setup.crowd_physics.is_none() && setup.platform_physics.is_none() {
        anyhow::bail!(
            "the scenario has no simulated crowd: set crowd.motion = \"social_force\" (or give the platform a [platform.drive] or [platform.stage])"
        );
    }
    let per_second = |cost: &PhysicsCost| cost.wall_s * 1e3 / cost.simulated_s.max(1e-9);
    let factor = |cost: &PhysicsCost| cost.simulated_s / cost.wall_s.max(1e-9);
    if let Some(cost) = &setup.crowd_physics {
        println!(
            "crowd physics: {} people, {:.1} s simulated at {} Hz in {:.3} s (one thread): {:.1} ms per simulated second, real-time factor {:.1}x",
            cost.people,
            cost.simulated_s,
            cost.step_hz,
            cost.wall_s,
            per_second(cost),
            factor(cost),
        );
    }
    if let Some(cost) = &setup.platform_physics {
        println!(
            "platform physics (its drive or stage): {:.1} s simulated at {} Hz in {:.4} s (one thread): {:.2} ms per simulated second, real-time factor {:.0}x",
            cost.simulated_s,
            cost.step_hz,
            cost.wall_s,
            per_second(cost),
            factor(cost),
        );
    }
    Ok(())
}

/// Runs the benchmark on sensor 0 of `setup`; with `dump`, writes the peer-comparison files there, the
/// dumped sweep cast `repeats` times (its best time is reported, as the peer script does for Embree, and
/// its median).
pub fn bench(setup: &Setup, dump: Option<&Path>, repeats: usize) -> anyhow::Result<()> {
    let sensor = setup
        .sensors
        .first()
        .context("the benchmark scenario has no sensor")?;
    let sweeps = sensor.lidar.sweeps_in(setup.duration).max(1);
    let settings = ScanSettings {
        max_pose_error_nanos: setup.max_pose_error_nanos,
        ..ScanSettings::new(setup.seed, 0)
    };
    let triangles: usize = setup
        .world
        .people
        .iter()
        .map(|p| p.body.triangle_count())
        .sum();
    println!(
        "bench: {} people ({} person triangles), {} static triangles, {} {} at {} Hz ({} x {} rays/sweep), {} threads",
        setup.world.people.len(),
        triangles,
        setup.world.statics.mesh().triangle_count(),
        sensor.name,
        sensor.lidar.profile().model,
        sensor.lidar.rate_hz(),
        sensor.lidar.rings(),
        sensor.lidar.columns(),
        rayon::current_num_threads(),
    );

    // One person's posing (skinning + BVH refit) on one core.
    let t0 = Instant::now();
    let mut posed = 0;
    for _ in 0..5 {
        for (i, p) in setup.world.people.iter().enumerate() {
            std::hint::black_box(PosedPerson::new(i, p, SimTime::from_nanos(1_000_000_000)));
            posed += 1;
        }
    }
    println!(
        "posing one person (skin + refit its BVH), one core: {:.3} ms",
        t0.elapsed().as_secs_f64() * 1e3 / posed as f64
    );
    // The same two steps apart, as a sweep runs them: each pose in the buffers of the person's pose
    // before.
    let (mut skin_s, mut refit_s) = (f64::INFINITY, f64::INFINITY);
    let mut spares: Vec<Option<PosedPerson>> = setup.world.people.iter().map(|_| None).collect();
    for round in 0..20 {
        let (mut skin, mut refit) = (0.0, 0.0);
        for ((i, p), spare) in setup.world.people.iter().enumerate().zip(&mut spares) {
            let t = SimTime::from_nanos(1_000_000_000 + round * 1_000_000);
            // The state (a gait pose) is the plan's work in a sweep, not the skin's.
            let state = p.state_at(t);
            let t0 = Instant::now();
            let pose = PosedPerson::skinned_reusing(i, p, t, state, spare.take());
            let t1 = Instant::now();
            pose.refit();
            refit += t1.elapsed().as_secs_f64();
            skin += (t1 - t0).as_secs_f64();
            *spare = Some(std::hint::black_box(pose));
        }
        skin_s = skin_s.min(skin);
        refit_s = refit_s.min(refit);
    }
    let people = setup.world.people.len().max(1) as f64;
    println!(
        "of which, in the buffers of the person's pose before, as in a sweep (best of 20 rounds): skin {:.3} ms, refit {:.3} ms",
        skin_s * 1e3 / people,
        refit_s * 1e3 / people
    );

    // Warm-up: page in the static BVH and the thread pool.
    let caster = || LidarCaster::new(&sensor.lidar, &sensor.track, &setup.world, settings.clone());
    let _ = caster().sweep(0);
    let started = Instant::now();
    let mut rays = 0;
    let mut poses = 0;
    let n = TIMED_SWEEPS.min(sweeps);
    let mut run = caster();
    for k in 0..n {
        let sweep = run.sweep(k);
        rays += sweep.stats.rays;
        poses += sweep.stats.poses_built;
    }
    let wall = started.elapsed().as_secs_f64();
    println!(
        "moving people (pose error ≤ {:.1} ms): {n} sweeps in {wall:.3} s = {:.1} sweeps/s, {:.2} Mrays/s, {:.1} poses built per sweep",
        setup.max_pose_error_nanos.as_millis_f64(),
        n as f64 / wall,
        rays as f64 / wall / 1e6,
        poses as f64 / n as f64,
    );

    let Some(dir) = dump else {
        return Ok(());
    };
    // The dumped sweep: people frozen at its start, so world.glb is exactly what was cast. It is timed as
    // in a run, after the sweep before it: people who moved are posed anew, people standing keep their pose,
    // and the static sensor keeps its rays' hits on the static world.
    let k = sweeps / 2;
    let frozen = ScanSettings {
        freeze_people: true,
        ..settings.clone()
    };
    let mut best = f64::INFINITY;
    let mut walls = Vec::with_capacity(repeats);
    let mut sweep = None;
    let mut phases = bodyscan_sensors::SweepTimings::default();
    for _ in 0..repeats {
        let mut run = LidarCaster::new(&sensor.lidar, &sensor.track, &setup.world, frozen.clone());
        let _ = run.sweep(k - 1);
        let t0 = Instant::now();
        let s = run.sweep(k);
        let wall = t0.elapsed().as_secs_f64();
        walls.push(wall);
        if wall < best {
            best = wall;
            phases = s.timings;
        }
        sweep = Some(std::hint::black_box(s));
    }
    let sweep = sweep.context("no repeat ran")?;
    walls.sort_by(f64::total_cmp);
    let median = walls[walls.len() / 2];
    let repeats = walls.len();
    // For comparison: the same sweep with nothing kept from the sweep before (every person posed, the
    // static world cast for every ray).
    let mut scratch = f64::INFINITY;
    for _ in 0..repeats {
        let mut run = LidarCaster::new(
            &sensor.lidar,
            &sensor.track,
            &setup.world,
            ScanSettings {
                keep_work: false,
                ..frozen.clone()
            },
        );
        let _ = run.sweep(k - 1);
        let t0 = Instant::now();
        std::hint::black_box(run.sweep(k));
        scratch = scratch.min(t0.elapsed().as_secs_f64());
    }
    // The same sweep once more with its rays kept and nothing reused: it must give the same hits.
    let check = LidarCaster::new(
        &sensor.lidar,
        &sensor.track,
        &setup.world,
        ScanSettings {
            keep_rays: true,
            keep_work: false,
            ..frozen
        },
    )
    .sweep(k);
    anyhow::ensure!(
        check
            .hit_distance_m
            .iter()
            .map(|t| t.to_bits())
            .eq(sweep.hit_distance_m.iter().map(|t| t.to_bits())),
        "the kept-work sweep and the from-scratch sweep disagree"
    );
    println!(
        "dump sweep with nothing kept from the sweep before: best of {repeats}: {:.6} s",
        scratch
    );
    let sweep = Sweep {
        rays: check.rays,
        ..sweep
    };
    println!(
        "dump sweep phases (best run): plan {:.2} ms, pose {:.2} ms, cast {:.2} ms, assemble {:.2} ms",
        phases.plan_s * 1e3,
        phases.pose_s * 1e3,
        phases.cast_s * 1e3,
        phases.assemble_s * 1e3
    );
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let world = setup.world.triangles_at(sweep.t_start);
    bodyscan_export::write_glb(&dir.join("world.glb"), &world.positions, &world.triangles)?;
    let mut ray_bytes = Vec::with_capacity(sweep.rays.len() * 24);
    for r in &sweep.rays {
        for v in r
            .origin
            .to_array()
            .into_iter()
            .chain(r.direction.to_array())
        {
            ray_bytes.extend_from_slice(&v.to_le_bytes());
        }
    }
    write_file(&dir.join("rays.bin"), &ray_bytes)?;
    let hit_bytes: Vec<u8> = sweep
        .hit_distance_m
        .iter()
        .flat_map(|t| t.to_le_bytes())
        .collect();
    write_file(&dir.join("hits.bin"), &hit_bytes)?;
    write_file(&dir.join("time.txt"), format!("{best:.6}\n").as_bytes())?;
    println!(
        "dump: sweep {k} (t = {:.3} s), people frozen at its start: {} rays ({} near people), {} triangles, {} poses built, best of {repeats}: {best:.6} s = {:.2} Mrays/s (median {:.6} s) -> {}",
        sweep.t_start.as_secs_f64(),
        sweep.rays.len(),
        sweep.stats.rays_near_people,
        world.triangle_count(),
        sweep.stats.poses_built,
        sweep.rays.len() as f64 / best / 1e6,
        median,
        dir.display()
    );
    Ok(())
}

fn write_file(path: &Path, bytes: &[u8]) -> anyhow::Result<()> {
    let mut f =
        std::fs::File::create(path).with_context(|| format!("cannot create {}", path.display()))?;
    f.write_all(bytes)
        .with_context(|| format!("cannot write {}", path.display()))?;
    Ok(())
}

/// Frames rendered for the camera figure (each at its own time, so people are posed anew).
const CAMERA_FRAMES: u64 = 12;

/// `bodyscan bench --camera`: render time of camera 0 of `setup`, one full frame (colour, metric depth,
/// instance and part segmentation from one cast per pixel, people posed for it), and of its 2D labels.
pub fn bench_camera(setup: &Setup) -> anyhow::Result<()> {
    let cam = setup
        .cameras
        .first()
        .context("the benchmark scenario has no [[cameras]] entry")?;
    let k = cam.camera.intrinsics();
    println!(
        "bench --camera: {} people, {} static triangles, {} {} ({} x {}, supersampling {}), {} threads",
        setup.world.people.len(),
        setup.world.statics.mesh().triangle_count(),
        cam.name,
        cam.camera.profile().model,
        k.width_px,
        k.height_px,
        cam.camera.settings().supersampling,
        rayon::current_num_threads(),
    );
    let frames = cam.camera.frames_in(setup.duration).clamp(1, CAMERA_FRAMES);
    // Timed twice: as a run renders (a static camera keeps each pixel's hit on the static world), and with
    // nothing kept from the frame before.
    for keep_work in [true, false] {
        let mut camera = cam.camera.clone();
        camera.set_keep_work(keep_work);
        let mut renderer = bodyscan_sensors::CameraRenderer::new(&camera, &cam.track, &setup.world);
        // One frame first: the ray table and the people's trees paged in, the kept work made.
        std::hint::black_box(renderer.render(0));
        let (mut render_s, mut best_s, mut annotate_s) = (0.0, f64::INFINITY, 0.0);
        let mut person_pixels = 0u64;
        for f in 1..=frames {
            let t0 = Instant::now();
            let frame = renderer.render(f);
            let dt = t0.elapsed().as_secs_f64();
            render_s += dt;
            best_s = best_s.min(dt);
            let t1 = Instant::now();
            let labels = std::hint::black_box(renderer.annotate(&frame));
            annotate_s += t1.elapsed().as_secs_f64();
            person_pixels += labels.iter().map(|p| p.visible_pixels as u64).sum::<u64>();
        }
        let n = frames as f64;
        println!(
            "camera frame {} x {} with depth and segmentation, people posed per frame{}: {:.1} ms mean, {:.1} ms best over {} frames; {:.0} person pixels a frame; 2D labels {:.2} ms",
            k.width_px,
            k.height_px,
            if keep_work {
                if cam.track.is_static() {
                    ", static world kept"
                } else {
                    " (moving camera: nothing to keep)"
                }
            } else {
                ", from scratch"
            },
            1e3 * render_s / n,
            1e3 * best_s,
            frames,
            person_pixels as f64 / n,
            1e3 * annotate_s / n
        );
    }
    Ok(())
}

/// `bodyscan bench --body`: the cost of MakeHuman bodies on one core — building one from macro
/// parameters, fitting one to a stature and mass, and posing it with a BVH refit — next to the
/// procedural body's.
pub fn bench_bodies(factory: &BodyFactory) -> anyhow::Result<()> {
    use bodyscan_human::makehuman::{MacroParameters, MakeHumanBody};
    use bodyscan_human::{walking_pose, Phenotype, ProceduralBody, Sex};
    use bodyscan_sim::world::{Motion, Person, PersonId, PosedPerson};
    use rand::Rng as _;

    let started = Instant::now();
    let assets = factory.makehuman()?;
    println!(
        "MakeHuman assets: {} macro targets, {} bones, skin {} vertices / {} triangles, loaded in {:.1} ms",
        assets.targets().len(),
        assets.rig().bones.len(),
        assets.skin_size().0,
        assets.skin_size().1,
        started.elapsed().as_secs_f64() * 1e3
    );
    let one_core = rayon::ThreadPoolBuilder::new().num_threads(1).build()?;
    one_core.install(|| -> anyhow::Result<()> {
        let mut rng = bodyscan_sim::rng::stream(0, bodyscan_sim::rng::StreamKey::Population { member: 7 });
        let params: Vec<MacroParameters> = (0..40)
            .map(|_| MacroParameters {
                gender: rng.random(),
                age: rng.random_range(0.06..1.0),
                muscle: rng.random(),
                weight: rng.random(),
                height: rng.random(),
                proportions: rng.random(),
                african: rng.random(),
                asian: rng.random(),
                caucasian: rng.random(),
                breast_size: rng.random(),
                breast_firmness: rng.random(),
                modifiers: Default::default(),
            })
            .collect();
        let _ = MakeHumanBody::build(assets, &params[0]);
        let t = Instant::now();
        for p in &params {
            std::hint::black_box(MakeHumanBody::build(assets, p));
        }
        let build_ms = t.elapsed().as_secs_f64() * 1e3 / params.len() as f64;
        println!("building a MakeHuman body from parameters, one core: {build_ms:.2} ms");

        let requests: Vec<(Sex, f32, f32, f32)> = (0..20)
            .map(|i| {
                let sex = if i % 2 == 0 { Sex::Female } else { Sex::Male };
                (sex, rng.random_range(20.0..70.0), rng.random_range(1.55..1.90), rng.random_range(55.0..95.0))
            })
            .collect();
        let t = Instant::now();
        let mut bodies = Vec::new();
        for &(sex, age, stature, mass) in &requests {
            let fit = MakeHumanBody::fit(assets, &MacroParameters::default(), sex, age, stature, Some(mass))?;
            bodies.push(fit.body);
        }
        println!(
            "fitting a MakeHuman body to a stature and mass (search + build), one core: {:.2} ms",
            t.elapsed().as_secs_f64() * 1e3 / requests.len() as f64
        );

        let procedural = ProceduralBody::build(&Phenotype::average(Sex::Male))?;
        for (label, body) in [("MakeHuman", bodies.swap_remove(0)), ("procedural", procedural)] {
            let triangles = body.triangle_count();
            let t = Instant::now();
            let person = Person::new(
                PersonId::nth(0),
                std::sync::Arc::new(body),
                Motion::Standing { position: glam::Vec2::ZERO, yaw_rad: 0.0 },
                0.5,
                0.4,
            );
            let bvh_ms = t.elapsed().as_secs_f64() * 1e3;
            let stature = person.body.phenotype.stature_m;
            let mut spare = None;
            let n = 200;
            let t = Instant::now();
            for k in 0..n {
                let mut state = person.state_at(SimTime::START);
                state.pose = walking_pose(k as f32 / n as f32, 1.4, stature);
                let posed = PosedPerson::from_state_reusing(0, &person, SimTime::START, state, spare.take());
                spare = Some(std::hint::black_box(posed));
            }
            let posing_ms = t.elapsed().as_secs_f64() * 1e3 / n as f64;
            // The same poses skinned only: what of the posing time is the BVH refit.
            let mut positions = Vec::new();
            let t = Instant::now();
            for k in 0..n {
                let skeleton = person.body.pose_skeleton(&walking_pose(k as f32 / n as f32, 1.4, stature));
                person.body.skin_into(&skeleton, &glam::Affine3A::IDENTITY, &mut positions);
                std::hint::black_box(&positions);
            }
            let skinning_ms = t.elapsed().as_secs_f64() * 1e3 / n as f64;
            println!(
                "{label} body ({triangles} triangles): first BVH build {bvh_ms:.2} ms; posing it and refitting its BVH, one core: {posing_ms:.3} ms (skinning {skinning_ms:.3} ms, refit {:.3} ms)",
                posing_ms - skinning_ms
            );
        }
        Ok(())
    })
}

/// Samples timed one at a time on one thread for the phase breakdown.
const PHASE_SAMPLES: u64 = 2_000;

/// Samples in a block of the fan-against-tree comparison.
const CAST_BLOCK: u64 = 100;

/// `bodyscan bench --generate`: training-set throughput of `spec` (the seed 001 spec by default): the
/// body pool's build time, then `samples` samples made and written to shard files in a temporary folder
/// exactly as `bodyscan generate` does (every core), then one thread's time per sample by phase.
pub fn bench_generate(
    spec: &Path,
    samples: u64,
    factory: &BodyFactory,
    stop: &std::sync::Arc<crate::signals::Stop>,
) -> anyhow::Result<()> {
    use crate::generate::{self, pool, sample};

    let (plan, _) = generate::load_plan(spec, &[], Some(samples), None)?;
    let ids = pool::identities(&plan, plan.spec.seed);
    let started = Instant::now();
    let pool = generate::build_pool(&plan, &ids, factory, true)?;
    let pool_s = started.elapsed().as_secs_f64();
    let threads = rayon::current_num_threads();
    println!(
        "bench --generate: {} ({} {} bodies of {} built in {:.1} s), {} samples, {} threads",
        spec.display(),
        ids.len(),
        plan.spec.bodies.source.name(),
        plan.population.name(),
        pool_s,
        samples,
        threads
    );
    let generator = sample::Generator::new(&plan, plan.spec.seed, &ids, &pool);
    let dir = tempfile::tempdir().context("cannot make a temporary folder")?;
    if let Err(signal) = stop.begin_writing() {
        anyhow::bail!("stopped by {}", crate::signals::signal_name(signal));
    }
    let mut report = generate::GenerateReport::default();
    let todo: Vec<u64> = (0..generate::spec::shard_count(&plan.spec)).collect();
    generate::make_shards(
        dir.path(),
        &plan,
        &generator,
        &todo,
        stop,
        true,
        &mut report,
    )?;
    let per_sample = |x: u64| x as f64 / report.samples.max(1) as f64;
    println!(
        "made and wrote {} samples in {:.2} s: {:.0} rays and {:.0} points on the person a sample, {:.1} kB a sample on disk, peak resident memory {:.0} MB",
        report.samples,
        report.samples_s,
        per_sample(report.rays),
        per_sample(report.person_points),
        per_sample(report.bytes) / 1e3,
        peak_resident_mb().unwrap_or(f64::NAN)
    );

    let mut scratch = sample::Scratch::default();
    let n = PHASE_SAMPLES.min(samples);
    let started = Instant::now();
    for i in 0..n {
        std::hint::black_box(generator.sample(i, &mut scratch));
    }
    let one = started.elapsed().as_secs_f64() / n as f64;
    let t = scratch.timings;
    let ms = |s: f64| 1e3 * s / n as f64;
    println!(
        "one thread, {n} samples: {:.3} ms a sample (pose {:.3} ms, cast {:.3} ms, label + depth image {:.3} ms; writing not included)",
        1e3 * one,
        ms(t.pose_s),
        ms(t.cast_s),
        ms(t.label_s)
    );
    // The person cast as a fan against its refitted tree, on the same samples, in alternating blocks so
    // that a change in the machine's speed falls on both.
    let tree = sample::Generator::new(&plan, plan.spec.seed, &ids, &pool)
        .with_target_cast(bodyscan_sensors::TargetCast::Tree);
    let (mut fan_scratch, mut tree_scratch) =
        (sample::Scratch::default(), sample::Scratch::default());
    for block in (0..n).step_by(CAST_BLOCK as usize) {
        let samples = block..(block + CAST_BLOCK).min(n);
        for (g, scratch) in [(&generator, &mut fan_scratch), (&tree, &mut tree_scratch)] {
            for i in samples.clone() {
                std::hint::black_box(g.sample(i, scratch));
            }
        }
    }
    let fan_s = fan_scratch.timings.pose_s + fan_scratch.timings.cast_s;
    let tree_s = tree_scratch.timings.pose_s + tree_scratch.timings.cast_s;
    println!(
        "one thread, the same {n} samples: pose + cast {:.3} ms a sample with the person cast as a fan, {:.3} ms with its refitted BVH ({:.2}x); as fans, {} of {} people posed had their BVH refitted (too near the sensor or passed too fast)",
        1e3 * fan_s / n as f64,
        1e3 * tree_s / n as f64,
        tree_s / fan_s.max(1e-12),
        fan_scratch.timings.refitted,
        fan_scratch.timings.people
    );
    println!(
        "{:.0} samples/s",
        report.samples as f64 / report.samples_s.max(1e-9)
    );
    Ok(())
}

/// Peak resident memory of this process, MB (Linux; `None` elsewhere).
fn peak_resident_mb() -> Option<f64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb / 1e3)
}
