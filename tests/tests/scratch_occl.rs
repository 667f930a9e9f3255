use gpmp_adapter::config::Setup;
use gpmp_adapter::segment_tool::Buffers;
use gpmp_core::collision::{capsules, Capsule, MAX_CAPSULES};
use gpmp_core::math::Point3;
use gpmp_core::perception::cloud::DepthFrame;
use gpmp_core::perception::free_space::belief_from_depth;
use gpmp_core::perception::segment::SegmentConfig;
use gpmp_core::perception::self_filter::clear_robot_pixels;
use gpmp_core::sensor::SensorModel;
use gpmp_hil::render::{full_camera, render};
use gpmp_hil::study::random_scene;
use rand::SeedableRng;

#[test]
fn scratch() {
    let setup = Setup::read(std::path::Path::new("../adapter/robot.toml")).unwrap();
    for n in [0usize, 3] {
        let scene = random_scene(gpmp_core::study::Size::Large, n.max(1), 0, 1).unwrap();
        let mut truth = scene.object_set();
        if n == 0 {
            while truth.len() > 0 {
                truth.remove(0);
            }
        }
        let cam = full_camera(&scene);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let f = render(
            &scene,
            &truth,
            &cam,
            Some(&mut rng),
            &SensorModel::default(),
        );
        let mut caps = [Capsule {
            a: Point3::origin(),
            b: Point3::origin(),
            radius: 0.0,
        }; MAX_CAPSULES];
        let home: Vec<f32> = std::env::var("HOME_Q")
            .map(|s| s.split(',').map(|x| x.parse().unwrap()).collect())
            .unwrap_or(setup.arm.home.to_vec());
        let k = capsules(&setup.arm.chain, &setup.arm.shape, &home, &mut caps);
        for c in &caps[..k] {
            println!("cap {:?} {:?} r {}", c.a, c.b, c.radius);
        }
        for filt in [false, true] {
            let mut d = f.depth.clone();
            let mut free = vec![0u16; d.len()];
            let cleared = if filt {
                clear_robot_pixels(&cam, &mut d, 0.001, &caps[..k], 0.02, &mut free).unwrap()
            } else {
                0
            };
            let zeros = d.iter().filter(|&&x| x == 0).count();
            let df = DepthFrame {
                depth: &d,
                camera: cam,
                scale: 0.001,
                free_to: &free,
            };
            let mut bufs = Buffers::new(640, 480);
            let (fits, _) = bufs
                .segment(&df, &SegmentConfig::default(), &mut rng)
                .unwrap();
            let b = belief_from_depth::<{ gpmp_hil::CELLS }>(
                &df,
                &bufs.mask,
                gpmp_core::study::grid_for(gpmp_core::study::Size::Large),
                &fits,
            )
            .unwrap();
            println!(
                "objects {} filter {filt}: cleared {cleared} zeros {zeros} fits {} occluded {}",
                truth.len(),
                fits.len(),
                b.occluded_count()
            );
        }
    }
}
