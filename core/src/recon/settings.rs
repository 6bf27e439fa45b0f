//! One documented settings struct for the alignment and consistency optimisation, shared
//! by the CLI settings file, the studio's sliders and `report.json`.
//!
//! `L_total = λa (λ_J2d L_J2d + λ_d L_d) + λc L_c + λp L_p + λsm L_sm + λfs L_fs` (paper
//! eq. 1, with L_align = L_J2d + L_d split so each half can be weighted). Every term is in
//! metres² (the reprojection error is converted to metres at the person's depth; the
//! smoothness terms are in m²/s² and m/s² as the paper defines them).

use serde::{Deserialize, Serialize};

/// Metadata of one tunable field: what a slider or a report needs.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct FieldInfo {
    pub name: &'static str,
    pub meaning: &'static str,
    pub unit: &'static str,
    pub default: f64,
    /// Sensible range (the slider's range).
    pub min: f64,
    pub max: f64,
    /// Log-scale slider.
    pub log: bool,
}

macro_rules! settings {
    ($(#[$m:meta])* pub struct $name:ident { $( $(#[doc = $doc:literal])* $field:ident : $unit:literal = $def:expr, [$min:expr, $max:expr], $log:expr; )* }) => {
        $(#[$m])*
        #[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
        #[serde(default, deny_unknown_fields)]
        pub struct $name {
            $( $(#[doc = $doc])* pub $field: f64, )*
        }

        impl Default for $name {
            fn default() -> Self {
                Self { $( $field: $def, )* }
            }
        }

        impl $name {
            /// Every field with its meaning, unit, default and range, in declaration order.
            pub const FIELDS: &'static [FieldInfo] = &[
                $( FieldInfo { name: stringify!($field), meaning: concat!($($doc),*), unit: $unit, default: $def, min: $min, max: $max, log: $log }, )*
            ];

            /// The value of a field by name.
            pub fn get(&self, name: &str) -> Option<f64> {
                match name {
                    $( stringify!($field) => Some(self.$field), )*
                    _ => None,
                }
            }

            /// Sets a field by name; `false` for an unknown name or a non-finite value.
            pub fn set(&mut self, name: &str, value: f64) -> bool {
                if !value.is_finite() {
                    return false;
                }
                match name {
                    $( stringify!($field) => { self.$field = value; true } )*
                    _ => false,
                }
            }
        }
    };
}

/// The macro for other stages' settings structs (same metadata, same `get`/`set`).
pub(crate) use settings;

settings! {
    /// Weights and thresholds of the reconstruction (see the module docs).
    pub struct ReconSettings {
        /// λa: weight of the alignment term L_align = λ_J2d L_J2d + λ_d L_d.
        lambda_align: "1" = 1.0, [0.0, 10.0], false;
        /// λ_J2d: weight of the 2D keypoint reprojection within L_align.
        lambda_j2d: "1" = 1.0, [0.0, 10.0], false;
        /// λ_d: weight of the camera-facing-vertex ↔ person-depth Chamfer within L_align.
        lambda_depth: "1" = 1.0, [0.0, 10.0], false;
        /// λc: weight of the contact term L_c (contact vertex ↔ scaled scene contact).
        lambda_contact: "1" = 2.0, [0.0, 100.0], true;
        /// Weight of the contact residual's component along the surface (1 = the paper's point-to-point L_c, 0 = only the distance across the surface).
        contact_tangential_weight: "1" = 0.0, [0.0, 1.0], false;
        /// λp: weight of the penetration term L_p (TSDF below −τ, Huber).
        lambda_penetration: "1" = 500.0, [0.0, 5000.0], true;
        /// λsm: weight of the trajectory smoothness L_sm (velocity² + |acceleration|).
        lambda_smooth: "1" = 0.0005, [0.0, 0.1], true;
        /// λfs: weight of foot snapping L_fs (feet within 0 < d ≤ τ_contact pulled onto the surface).
        lambda_foot_snap: "1" = 5.0, [0.0, 100.0], true;
        /// λst: weight of stillness L_st (a vertex in contact on two consecutive frames does not slide along the surface: no foot skate).
        lambda_still: "1" = 50.0, [0.0, 1000.0], true;
        /// Huber threshold of the stillness residual (a slide beyond it is pulled back less: a foot that really slides).
        still_huber_m: "m" = 0.01, [0.001, 0.1], true;
        /// τ: penetration slack; only penetration deeper than this is penalised.
        penetration_slack_m: "m" = 0.005, [0.0, 0.05], false;
        /// The hard bound after consistency: no body vertex deeper than this into the terrain (the smallest smooth move of the frames that meets it; 0 = off).
        penetration_bound_m: "m" = 0.02, [0.0, 0.2], false;
        /// The bound moves no frame further than this along any axis; a frame that would need more is reported (the terrain or the pose is wrong there).
        penetration_bound_move_m: "m" = 0.1, [0.0, 1.0], false;
        /// Huber threshold of the penetration penalty.
        penetration_huber_m: "m" = 0.02, [0.001, 0.2], true;
        /// τ_contact: foot-snapping band above the surface.
        foot_snap_band_m: "m" = 0.04, [0.0, 0.2], false;
        /// Huber threshold of the reprojection residual, at the person's depth.
        j2d_huber_m: "m" = 0.03, [0.001, 0.5], true;
        /// Keypoints below this confidence are ignored.
        j2d_min_confidence: "1" = 0.3, [0.0, 1.0], false;
        /// Huber threshold of the depth Chamfer distances.
        depth_huber_m: "m" = 0.05, [0.005, 0.5], true;
        /// Camera-facing vertices: normal within this angle of the view ray.
        facing_angle_deg: "deg" = 65.0, [10.0, 90.0], false;
        /// Camera-facing vertices sampled per frame for L_d.
        depth_vertices_per_frame: "count" = 100.0, [20.0, 2000.0], true;
        /// Person depth points sampled per frame for L_d.
        depth_points_per_frame: "count" = 100.0, [20.0, 2000.0], true;
        /// Body vertices tested for penetration (farthest-point subset plus contact vertices).
        penetration_vertices: "count" = 250.0, [50.0, 10000.0], true;
        /// Vertices further than this above the terrain are skipped by L_p until the next refresh.
        penetration_active_m: "m" = 0.05, [0.01, 1.0], true;
        /// Iterations between refreshes of nearest-neighbour correspondences and active sets.
        refresh_every: "iterations" = 3.0, [1.0, 20.0], false;
        /// Maximum solver iterations per stage.
        max_iterations: "iterations" = 40.0, [1.0, 500.0], true;
        /// Converged when the total loss drops by less than this fraction in a step.
        relative_tolerance: "1" = 1e-4, [1e-8, 1e-1], true;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fields_table_matches_the_struct() {
        let s = ReconSettings::default();
        assert!(ReconSettings::FIELDS.len() >= 15);
        let mut names = std::collections::HashSet::new();
        for f in ReconSettings::FIELDS {
            assert!(names.insert(f.name), "duplicate {}", f.name);
            assert_eq!(s.get(f.name), Some(f.default), "{}", f.name);
            assert!(
                f.min <= f.default && f.default <= f.max,
                "{} default outside its range",
                f.name
            );
            assert!(!f.meaning.is_empty());
        }
        let mut t = s.clone();
        assert!(t.set("lambda_contact", 3.5));
        assert_eq!(t.lambda_contact, 3.5);
        assert!(!t.set("nope", 1.0));
        assert!(!t.set("lambda_contact", f64::NAN));
    }

    #[test]
    fn settings_file_round_trip_and_unknown_keys() {
        let s = ReconSettings {
            lambda_smooth: 0.01,
            ..Default::default()
        };
        let text = toml::to_string(&s).unwrap();
        let back: ReconSettings = toml::from_str(&text).unwrap();
        assert_eq!(back, s);
        let partial: ReconSettings = toml::from_str("lambda_contact = 7.0").unwrap();
        assert_eq!(partial.lambda_contact, 7.0);
        assert_eq!(partial.lambda_align, 1.0);
        let bad = toml::from_str::<ReconSettings>("lambda_contct = 7.0")
            .unwrap_err()
            .to_string();
        assert!(bad.contains("lambda_contct"), "{bad}");
    }
}
