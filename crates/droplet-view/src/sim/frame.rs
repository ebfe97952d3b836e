//! Frame encoding: the backend's particles (id order), the box and the colouring
//! attribute into one binary stream message ([`crate::format`]).

use crate::format::{AttributeKind, Encoding, FrameInfo, encode_frame};
use crate::protocol::ColorBy;
use droplet::Backend;

/// Encodes frames, keeping its scratch between them.
#[derive(Debug, Default)]
pub(crate) struct FrameEncoder {
    attribute: Vec<f32>,
}

impl FrameEncoder {
    /// Writes the backend's current particles into `out` (cleared first), with the
    /// attribute `color` asks for, compact or full precision.
    pub fn encode(
        &mut self,
        backend: &dyn Backend,
        color: ColorBy,
        compact: bool,
        out: &mut Vec<u8>,
    ) {
        let frame = backend.frame();
        let b = backend.container();
        let info = FrameInfo {
            step: frame.step,
            time: frame.time,
            box_center: b.center.into(),
            box_half_size: b.half_size,
            box_orientation: b.orientation.to_array(),
        };
        self.attribute.clear();
        let kind = match color {
            ColorBy::Speed => {
                self.attribute.extend(
                    frame
                        .velocities
                        .iter()
                        .map(|&v| glam::Vec3A::from(v).length()),
                );
                AttributeKind::Speed
            }
            ColorBy::Density => {
                self.attribute.extend_from_slice(&frame.densities);
                AttributeKind::Density
            }
            ColorBy::Surface => {
                self.attribute
                    .extend(backend.surface_flags().into_iter().map(f32::from));
                AttributeKind::Surface
            }
            ColorBy::None => AttributeKind::None,
        };
        let attribute = (kind != AttributeKind::None).then_some((kind, &self.attribute[..]));
        let encoding = if compact {
            Encoding::COMPACT
        } else {
            Encoding::FULL
        };
        encode_frame(&info, &frame.positions, attribute, encoding, out);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::format::decode_frame;
    use droplet::backend::{self, BackendKind, Threads};

    fn backend() -> Box<dyn Backend> {
        let scene = droplet::Scene::from_toml_str(
            "version = 1\n[simulation]\nparticle_spacing = 0.04\n[material]\nsurface_tension = 0.5\n\
             [[fluid]]\nshape = \"box\"\nmin = [-0.2, -0.2, -0.2]\nmax = [0.2, 0.2, 0.2]\n",
            "cube",
        )
        .unwrap();
        let mut b = backend::build(
            scene.resolve().unwrap(),
            BackendKind::Cpu,
            Threads::Count(1),
        )
        .unwrap();
        for _ in 0..3 {
            b.step().unwrap();
        }
        b
    }

    /// Each colouring carries its attribute in id order, the positions as the frame's.
    #[test]
    fn frames_carry_the_particles_and_the_attribute_asked_for() {
        let b = backend();
        let frame = b.frame();
        let mut encoder = FrameEncoder::default();
        let mut out = Vec::new();
        for (color, kind) in [
            (ColorBy::None, AttributeKind::None),
            (ColorBy::Speed, AttributeKind::Speed),
            (ColorBy::Density, AttributeKind::Density),
            (ColorBy::Surface, AttributeKind::Surface),
        ] {
            encoder.encode(&*b, color, false, &mut out);
            let d = decode_frame(&out).unwrap();
            assert_eq!(d.info.step, 3);
            assert_eq!(d.positions, frame.positions);
            let expected: Vec<f32> = match color {
                ColorBy::None => {
                    assert_eq!(d.attribute, None);
                    continue;
                }
                ColorBy::Speed => frame
                    .velocities
                    .iter()
                    .map(|&v| glam::Vec3A::from(v).length())
                    .collect(),
                ColorBy::Density => frame.densities.clone(),
                ColorBy::Surface => b.surface_flags().into_iter().map(f32::from).collect(),
            };
            assert_eq!(d.attribute, Some((kind, expected)), "{color:?}");
        }
        // The cube has a surface.
        assert!(b.surface_flags().contains(&1));
        encoder.encode(&*b, ColorBy::Speed, true, &mut out);
        let d = decode_frame(&out).unwrap();
        assert_eq!(d.positions.len(), b.len());
    }
}
