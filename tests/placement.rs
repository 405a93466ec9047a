//! Placement of drawn particles (`particles.placement`, `region_y`,
//! `wall_margin`, `gap`, `initial_velocity`, `spin`), on the path a run takes
//! (Case::parse -> Units::new -> model::engine_init): random sequential
//! addition keeps its gap, its region and its count, refuses a fraction it
//! cannot reach with the key, the value and the reason; a spin "flow" is half
//! the fluid's vorticity.

use psc_lbm::case::Case;
use psc_lbm::engine::ParticleInit;
use psc_lbm::units::Units;

/// 200 x 50 cells of 20 um (4 mm x 1 mm), 5-cell disks (100 um), Poiseuille start.
fn case(particles: &str) -> String {
    format!(
        r#"
[physical]
width = 1.0e-3
length = 4.0e-3
velocity = 1.0
velocity_kind = "mean"
reynolds = 20.0
[numerical]
cells_across = 50
lattice_velocity = 0.05
initial = "poiseuille"
steps = 10
[particles]
coupling = "four-way"
diameter = 1.0e-4
density = 2000.0
substeps = 10
stiffness_lattice = 0.1
{particles}
"#
    )
}

/// The error message of a case that must be refused.
fn refused(text: &str) -> String {
    match start(text) {
        Ok(_) => panic!("accepted:\n{text}"),
        Err(e) => format!("{e:#}"),
    }
}

fn start(text: &str) -> anyhow::Result<(ParticleInit, Units)> {
    let case = Case::parse(text)?;
    let units = Units::new(&case)?;
    let init = psc_lbm::model::engine_init(&case, &units)?;
    Ok((init.particles.expect("particles"), units))
}

/// Random sequential addition at 30 % of a region away from the walls, with
/// a gap of one cell: the count is the fraction of the region's area (to one
/// disk), every pair is at least 2 r + gap apart (brute force), every disk is
/// inside the region and the wall margin, the same seed gives the same disks.
#[test]
fn random_placement_keeps_region_gap_and_fraction() {
    let text = case(
        "placement = \"random\"\nvolume_fraction = 0.3\nregion_x = [1.0e-3, 3.0e-3]\n\
         region_y = [0.0, 0.8e-3]\nwall_margin = 1.0e-4\ngap = 2.0e-5\nseed = 11",
    );
    let (pi, u) = start(&text).unwrap();
    let p = &pi.particles;
    let r = 2.5;
    // region 100 x 40 cells: 0.3 of it is 1200 / (pi 6.25) = 61.1 disks
    let region = 100.0 * 40.0;
    assert_eq!(
        p.len(),
        (0.3 * region / (std::f64::consts::PI * r * r)).round() as usize
    );
    let achieved = p.len() as f64 * std::f64::consts::PI * r * r / region;
    assert!((achieved - 0.3).abs() < std::f64::consts::PI * r * r / region);
    assert_eq!(u.dx, 2.0e-5);
    for (i, a) in p.x.iter().enumerate() {
        // x in [50, 150] cells, y in [margin 5, 40] cells, less the radius
        assert!(a[0] >= 50.0 + r && a[0] <= 150.0 - r, "{a:?}");
        assert!(a[1] >= 5.0 + r && a[1] <= 40.0 - r, "{a:?}");
        for b in &p.x[..i] {
            let d = ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt();
            assert!(d >= 2.0 * r + 1.0 - 1e-12, "{d} between {a:?} and {b:?}");
        }
    }
    let (again, _) = start(&text).unwrap();
    assert_eq!(again.particles.x, p.x);
    let (other, _) = start(&text.replace("seed = 11", "seed = 12")).unwrap();
    assert_ne!(other.particles.x, p.x);
}

/// A fraction beyond what random sequential addition reaches (its jamming limit
/// is 0.547; with a gap of one cell on 5-cell disks the disks' reach is 6
/// cells, so 0.45 of disks is 0.65 of reach) is refused naming the key, the
/// value, how far it got and what to do.
#[test]
fn random_placement_refuses_what_cannot_be_placed() {
    let text = case("placement = \"random\"\nvolume_fraction = 0.45\ngap = 2.0e-5");
    let msg = refused(&text);
    for part in [
        "particles.volume_fraction",
        "0.45",
        "random sequential addition placed",
        "jam near 0.547",
        "placement = \"lattice\"",
    ] {
        assert!(msg.contains(part), "message lacks {part:?}: {msg}");
    }
    // a region narrower than a disk
    let text =
        case("placement = \"random\"\ncount = 3\nregion_y = [0.0, 1.5e-4]\nwall_margin = 1.0e-4");
    let msg = refused(&text);
    assert!(
        msg.contains("particles.wall_margin") && msg.contains("narrower than a disk"),
        "{msg}"
    );
    let text = case("count = 3\nregion_y = [0.5e-3, 2.0e-3]");
    let msg = refused(&text);
    assert!(
        msg.contains("particles.region_y") && msg.contains("width"),
        "{msg}"
    );
}

/// In Poiseuille flow u(y) = 6 U y (H - y) / H^2 the vorticity is -du/dy, so a
/// disk given the flow's spin turns at -3 U (H - 2 y) / H^2, exactly (the
/// differences are second order, exact on a parabola, and bilinear
/// interpolation is exact on the linear vorticity; tolerance: round-off). A
/// given velocity and spin replace the flow's.
#[test]
fn spin_from_the_flow_is_half_the_vorticity() {
    let (pi, u) = start(&case(
        "count = 20\nspin = \"flow\"\nvelocity_fraction = 1.0",
    ))
    .unwrap();
    let h = u.ny as f64;
    let um = u.u_mean_lb;
    let mut worst: f64 = 0.0;
    for k in 0..pi.particles.len() {
        let yc = pi.particles.x[k][1];
        // the lattice's parabola has its walls half a cell beyond the first and last rows
        let expect = -3.0 * um * (h - 2.0 * yc) / (h * h);
        worst = worst.max((pi.particles.omega[k] - expect).abs() / (3.0 * um / h));
        let ux = 6.0 * um * yc * (h - yc) / (h * h);
        assert!(
            (pi.particles.v[k][0] - ux).abs() < 1e-3 * um,
            "{} vs {ux}",
            pi.particles.v[k][0]
        );
    }
    assert!(worst < 1e-9, "spin off by {worst} of the wall's");
    let (pi, u) = start(&case(
        "count = 20\nspin = 50.0\ninitial_velocity = [0.5, -0.1]",
    ))
    .unwrap();
    for k in 0..pi.particles.len() {
        assert_eq!(pi.particles.omega[k], 50.0 * u.dt);
        assert_eq!(pi.particles.v[k], [u.velocity_lb(0.5), u.velocity_lb(-0.1)]);
    }
}

/// Size classes: the counts follow the shares by number exactly (largest
/// remainder), each class has its diameter and density, the classes are mixed
/// over the drawing order (so over the region), and a volume fraction is
/// filled to within one disk of the largest class.
#[test]
fn size_classes_share_the_count_and_fill_the_fraction() {
    let classes = "\n[[particles.classes]]\ndiameter = 1.0e-4\nfraction = 0.7\n\
                   [[particles.classes]]\ndiameter = 1.6e-4\ndensity = 3000.0\nfraction = 0.3\n";
    let text = case(&format!("count = 40\nplacement = \"random\"{classes}"));
    let (pi, u) = start(&text).unwrap();
    let p = &pi.particles;
    let small = (0..p.len()).filter(|&k| p.radius[k] == 2.5).count();
    let large = (0..p.len()).filter(|&k| p.radius[k] == 4.0).count();
    assert_eq!((small, large), (28, 12));
    for k in 0..p.len() {
        let rho = if p.radius[k] == 2.5 { 2000.0 } else { 3000.0 };
        assert_eq!(p.density[k], rho / 1.205, "particle {k}");
    }
    // mixed: the larger class is not all at one end of the order
    let first_large = (0..p.len()).position(|k| p.radius[k] == 4.0).unwrap();
    let last_large = (0..p.len()).rposition(|k| p.radius[k] == 4.0).unwrap();
    assert!(
        first_large < 20 && last_large >= 20,
        "{first_large} {last_large}"
    );
    // the pairs keep apart across the sizes
    for i in 0..p.len() {
        for j in 0..i {
            let d = ((p.x[i][0] - p.x[j][0]).powi(2) + (p.x[i][1] - p.x[j][1]).powi(2)).sqrt();
            assert!(d >= p.radius[i] + p.radius[j], "{i} {j}");
        }
    }
    let text = case(&format!("volume_fraction = 0.2{classes}"));
    let (pi, _) = start(&text).unwrap();
    let area: f64 = pi
        .particles
        .radius
        .iter()
        .map(|r| std::f64::consts::PI * r * r)
        .sum();
    let region = (u.nx * u.ny) as f64;
    assert!(
        (area / region - 0.2).abs() < std::f64::consts::PI * 16.0 / region,
        "{}",
        area / region
    );
}

/// A log-normal size distribution: 20 000 diameters drawn with median 30 um
/// and geometric standard deviation 1.4 (bounds 10 and 120 um, 3.3 and 4.1
/// geometric deviations out, so the truncation moves neither by more than
/// 0.3 %) have that median and that geometric deviation to 2 % (sampling error
/// of the median 1.25 sigma / sqrt(n) = 0.3 %, of sigma 0.5 %), all inside
/// the bounds; a volume fraction is filled to within one largest disk.
#[test]
fn log_normal_sizes_have_their_median_and_spread() {
    let text = case("count = 20000\n[particles.size_distribution]\nmedian = 3.0e-5\ngsd = 1.4\nmin = 1.0e-5\nmax = 1.2e-4")
        .replace("cells_across = 50", "cells_across = 500");
    let case_ = Case::parse(&text).unwrap();
    let u = Units::new(&case_).unwrap();
    let spec = case_.particles.as_ref().unwrap();
    let sizes = psc_lbm::model::drawn_sizes(spec, &case_, &u).unwrap();
    assert_eq!(sizes.len(), 20000);
    let mut d: Vec<f64> = sizes.iter().map(|s| 2.0 * s.0 * u.dx).collect();
    assert!(d.iter().all(|&x| (1.0e-5..=1.2e-4).contains(&x)));
    d.sort_by(f64::total_cmp);
    let median = 0.5 * (d[9999] + d[10000]);
    let ln: Vec<f64> = d.iter().map(|x| x.ln()).collect();
    let mean = ln.iter().sum::<f64>() / ln.len() as f64;
    let sd = (ln.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (ln.len() - 1) as f64).sqrt();
    eprintln!(
        "log-normal: median {median:.4e} m (3e-5), gsd {:.4} (1.4)",
        sd.exp()
    );
    assert!((median / 3.0e-5 - 1.0).abs() < 0.02, "median {median}");
    assert!((sd.exp() / 1.4 - 1.0).abs() < 0.02, "gsd {}", sd.exp());
    let text = text.replace("count = 20000", "volume_fraction = 0.1");
    let case_ = Case::parse(&text).unwrap();
    let sizes = psc_lbm::model::drawn_sizes(case_.particles.as_ref().unwrap(), &case_, &u).unwrap();
    let area: f64 = sizes.iter().map(|s| std::f64::consts::PI * s.0 * s.0).sum();
    let region = (u.nx * u.ny) as f64;
    let largest = std::f64::consts::PI * (0.5 * 1.2e-4 / u.dx).powi(2);
    assert!((area - 0.1 * region).abs() <= largest, "{}", area / region);
}
