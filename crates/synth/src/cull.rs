//! Conservative culling for the ray caster: which primitives a bundle of rays can possibly hit.
//!
//! Every ray of a bundle leaves one apex (the eye for camera rays, the light for shadow rays,
//! read backwards) within a cone of half-angle `a` round an axis. A primitive's bounding sphere
//! (centre `c`, radius `r`, apex outside it) subtends the half-angle `asin(r / |c - apex|)`; a ray
//! at a larger angle from `c - apex` misses the sphere, so a primitive is left out only when the
//! angle between the axis and `c - apex` exceeds both half-angles together (plus a margin far
//! above rounding error). Primitives left out would have been rejected by the per-ray bounding
//! sphere test anyway, so culled tracing returns exactly what tracing every primitive returns.

use glam::DVec3;

/// Angular margin (radians) added to every cone test; rounding errors are ~1e-8 rad at most.
const MARGIN: f64 = 1e-6;

/// A bundle of rays from `apex` within `half_angle` of the unit `axis` (`half_angle >= PI`: any
/// direction).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Cone {
    pub apex: DVec3,
    pub axis: DVec3,
    pub half_angle: f64,
}

impl Cone {
    /// The smallest cone round the (non-zero) mean direction of `dirs` that holds all of them.
    /// Exact for the corner rays of a pixel rectangle, whose directions on the image plane fill a
    /// convex set: the set of directions within an angle of the axis meets that plane in an
    /// ellipse, which holds the rectangle when it holds its corners.
    pub fn around(apex: DVec3, dirs: &[DVec3]) -> Self {
        let units: Vec<DVec3> = dirs.iter().map(|d| d.normalize()).collect();
        let axis = units.iter().copied().sum::<DVec3>().normalize();
        let half_angle = units.iter().map(|u| angle(axis, *u)).fold(0.0, f64::max);
        Self { apex, axis, half_angle }
    }

    /// Whether some ray of the cone may meet the sphere `(c, r)`; `None` (unbounded: the room)
    /// always may.
    pub fn may_hit(&self, sphere: Option<(DVec3, f64)>) -> bool {
        let Some((c, r)) = sphere else { return true };
        let v = c - self.apex;
        let dist = v.length();
        // Apex inside (or on) the sphere: every direction hits it.
        if dist <= r * (1.0 + 1e-6) + 1e-9 || self.half_angle >= std::f64::consts::PI {
            return true;
        }
        angle(self.axis, v / dist) <= self.half_angle + (r / dist).asin() + MARGIN
    }
}

/// Angle between two unit vectors.
fn angle(a: DVec3, b: DVec3) -> f64 {
    a.dot(b).clamp(-1.0, 1.0).acos()
}

/// The primitives (ascending indices) that rays of `cone` may hit, among those `keep` allows.
pub(crate) fn candidates(cone: &Cone, spheres: &[Option<(DVec3, f64)>], keep: impl Fn(usize) -> bool) -> Vec<u32> {
    (0..spheres.len()).filter(|&i| keep(i) && cone.may_hit(spheres[i])).map(|i| i as u32).collect()
}

/// The shadow casters that may block a shadow ray from any point within `rho` of `m` to the
/// light at `light`: the cone from the light round the ball `(m, rho)`, and only spheres that
/// start no further from the light than the farthest start point.
pub(crate) fn shadow_candidates(
    light: DVec3,
    m: DVec3,
    rho: f64,
    spheres: &[Option<(DVec3, f64)>],
    casts: impl Fn(usize) -> bool,
) -> Vec<u32> {
    let v = m - light;
    let dist = v.length();
    let half_angle = if dist > rho * (1.0 + 1e-6) + 1e-9 { (rho / dist).asin() } else { std::f64::consts::PI };
    let axis = if dist > 0.0 { v / dist } else { DVec3::Z };
    let cone = Cone { apex: light, axis, half_angle };
    let reach = dist + rho + 1e-6;
    candidates(&cone, spheres, |i| casts(i) && spheres[i].is_none_or(|(c, r)| (c - light).length() - r <= reach))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cone_keeps_spheres_its_rays_can_reach_and_drops_far_off_ones() {
        let cone = Cone::around(
            DVec3::ZERO,
            &[DVec3::new(-0.1, -0.1, 1.0), DVec3::new(0.1, 0.1, 1.0), DVec3::new(0.1, -0.1, 1.0), DVec3::new(-0.1, 0.1, 1.0)],
        );
        assert!((cone.half_angle - (0.1f64.hypot(0.1)).atan()).abs() < 1e-12);
        // Straight ahead, and just grazing the corner ray's direction.
        assert!(cone.may_hit(Some((DVec3::new(0.0, 0.0, 5.0), 0.1))));
        let corner = DVec3::new(0.1, 0.1, 1.0).normalize() * 10.0;
        let side = DVec3::new(1.0, -1.0, 0.0).normalize();
        assert!(cone.may_hit(Some((corner + side * 0.999, 1.0))));
        // Far to the side, or behind the apex.
        assert!(!cone.may_hit(Some((DVec3::new(5.0, 0.0, 1.0), 0.5))));
        assert!(!cone.may_hit(Some((DVec3::new(0.0, 0.0, -5.0), 1.0))));
        // Apex inside the sphere, and the unbounded room.
        assert!(cone.may_hit(Some((DVec3::new(0.0, 3.0, 0.0), 3.5))));
        assert!(cone.may_hit(None));
    }

    #[test]
    fn shadow_candidates_skip_casters_beyond_the_points_and_non_casters() {
        let light = DVec3::new(0.0, 0.0, 3.0);
        let spheres =
            [None, Some((DVec3::new(0.0, 0.0, 1.5), 0.2)), Some((DVec3::new(0.0, 0.0, -2.0), 0.5)), Some((DVec3::new(0.0, 0.0, 1.0), 0.2))];
        // Points round the origin: the sphere between them and the light may block, the one
        // below them cannot, index 3 does not cast shadows, the room (0) is no caster either.
        let got = shadow_candidates(light, DVec3::ZERO, 0.3, &spheres, |i| i == 1 || i == 2);
        assert_eq!(got, vec![1]);
    }
}
