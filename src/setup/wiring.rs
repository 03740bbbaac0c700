//! A resolved scenario's sensors, as the scheduler runs them, and what export writes besides their captures.

use bodyscan_export::CaptureOptions;
use bodyscan_sensors::{
    CameraSensor, ImuSensor, LidarSensor, PanAim, PanSensor, ScanSettings, Sensor,
};

use super::{SensorSetup, Setup};

impl Setup {
    /// The sensors in scheduling order — LiDARs, pan scanners (each with the LiDAR its tracker uses, if
    /// any), IMUs, cameras, each in scenario order — which breaks ties between captures that start at the
    /// same instant. (Resolving checks that no LiDAR feeds two trackers.)
    pub fn sensors(&self) -> Vec<Sensor<'_>> {
        let lidar = |sensor, keep_rays| self.lidar(sensor, keep_rays);
        let tracking: Vec<usize> = self
            .pan_scanners
            .iter()
            .filter_map(|p| p.tracker_sensor)
            .collect();
        let mut out: Vec<Sensor> = self
            .sensors
            .iter()
            .enumerate()
            .filter(|(i, _)| !tracking.contains(i))
            .map(|(_, s)| Sensor::Lidar(lidar(s, false)))
            .collect();
        out.extend(self.pan_scanners.iter().map(|pan| {
            let aim = PanAim {
                control: pan.control,
                start_rad: pan.start_rad,
                person: pan.person,
                target_period_nanos: pan.target_period,
                // A tracker needs its sensor's rays, to know the empty room's range along each.
                tracker_lidar: pan.tracker_sensor.map(|i| lidar(&self.sensors[i], true)),
            };
            Sensor::Pan(Box::new(PanSensor::new(
                &pan.name,
                &pan.device,
                &pan.track,
                &self.world,
                pan.settings.clone(),
                aim,
                self.duration,
            )))
        }));
        out.extend(self.imus.iter().map(|imu| {
            Sensor::Imu(Box::new(ImuSensor::new(
                &imu.name,
                imu.imu.clone(),
                &self.world,
                self.duration,
            )))
        }));
        out.extend(self.cameras.iter().map(|c| {
            Sensor::Camera(CameraSensor::new(
                &c.name,
                &c.camera,
                &c.track,
                &self.world,
                self.duration,
            ))
        }));
        out
    }

    /// LiDAR `sensor` as the scheduler runs it; `keep_rays` for a tracker's input.
    fn lidar<'s>(&'s self, sensor: &'s SensorSetup, keep_rays: bool) -> LidarSensor<'s> {
        let settings = ScanSettings {
            max_pose_error_nanos: self.max_pose_error_nanos,
            keep_rays,
            ..ScanSettings::new(self.seed, sensor.index)
        };
        LidarSensor::new(
            &sensor.name,
            &sensor.lidar,
            &sensor.track,
            &self.world,
            settings,
            self.duration,
        )
    }

    /// What export writes besides each capture's records: `/scene` on the first LiDAR's sweeps, each
    /// camera's streams, image files, and what the ros2 profile's scans and IMU samples state (range
    /// limits, noise).
    pub fn capture_options(&self) -> CaptureOptions {
        CaptureOptions {
            scene_sensor: self
                .sensors
                .first()
                .filter(|_| self.scene)
                .map(|s| s.name.clone()),
            camera_streams: self
                .cameras
                .iter()
                .map(|c| (c.name.clone(), c.streams.clone()))
                .collect(),
            camera_files: self.camera_files,
            scan_range_limits_m: self
                .sensors
                .iter()
                .map(|s| (s.name.clone(), s.lidar.profile()))
                .chain(
                    self.pan_scanners
                        .iter()
                        .map(|p| (p.name.clone(), p.device.scanner().profile())),
                )
                .map(|(name, p)| (name, (p.min_range_m, p.max_range_m)))
                .collect(),
            imu_covariances: self
                .imus
                .iter()
                .map(|i| (i.name.clone(), i.covariance))
                .collect(),
        }
    }
}
