//! The Sun: a fixed inertial direction over a run (a 600 s run moves the true Sun by 0.025°),
//! and the Earth's shadow as a cylinder of the Earth's radius behind the Earth (umbra and
//! penumbra differ by ≈ 0.5° of orbit arc at 500 km, about 10 s of a 95 min orbit).

use nalgebra::Vector3;

/// Sun direction model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sun {
    /// Unit vector towards the Sun, inertial axes.
    pub dir_inertial: Vector3<f64>,
    /// Whether the Earth's shadow is modelled.
    pub eclipses: bool,
    /// Earth radius used for the shadow, m.
    pub earth_radius_m: f64,
}

impl Sun {
    /// From the scenario.
    pub fn from_config(s: &smsnav_config::Sun, earth_radius_m: f64) -> Sun {
        let (ra, dec) = (
            s.right_ascension_deg.to_radians(),
            s.declination_deg.to_radians(),
        );
        Sun {
            dir_inertial: Vector3::new(dec.cos() * ra.cos(), dec.cos() * ra.sin(), dec.sin()),
            eclipses: s.eclipses,
            earth_radius_m,
        }
    }

    /// Whether an Earth-centred inertial point is in the Earth's (cylindrical) shadow.
    pub fn in_shadow(&self, r_inertial_m: &Vector3<f64>) -> bool {
        if !self.eclipses {
            return false;
        }
        let along = r_inertial_m.dot(&self.dir_inertial);
        along < 0.0 && (r_inertial_m - self.dir_inertial * along).norm() < self.earth_radius_m
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shadow_behind_the_earth_only() {
        let sun = Sun {
            dir_inertial: Vector3::x(),
            eclipses: true,
            earth_radius_m: 6.378e6,
        };
        assert!(
            sun.in_shadow(&Vector3::new(-6.9e6, 0.0, 0.0)),
            "anti-sun side, on the axis"
        );
        assert!(
            sun.in_shadow(&Vector3::new(-6.9e6, 6.0e6, 0.0)),
            "inside the cylinder"
        );
        assert!(
            !sun.in_shadow(&Vector3::new(-6.9e6, 6.5e6, 0.0)),
            "outside the cylinder"
        );
        assert!(
            !sun.in_shadow(&Vector3::new(6.9e6, 0.0, 0.0)),
            "sunlit side"
        );
        assert!(!sun.in_shadow(&Vector3::new(0.0, 6.9e6, 0.0)), "terminator");
        let no_eclipse = Sun {
            eclipses: false,
            ..sun
        };
        assert!(!no_eclipse.in_shadow(&Vector3::new(-6.9e6, 0.0, 0.0)));
    }
}
