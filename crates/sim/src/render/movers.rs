//! The movers in the picture: their parts as shapes, placed anew for each frame.

use super::*;
use crate::movers::{MoverKind, MoverPose};

impl Scene {
    /// Puts the movers where `poses` says, replacing their parts of the last frame: a
    /// person is two legs (swinging as it walks), a torso and a head; a moving cylinder one
    /// capped cylinder.
    pub(crate) fn place_movers(&mut self, poses: &[MoverPose]) {
        self.shapes.truncate(self.movers_from);
        let part = |x: f64, y: f64, radius: f64, bottom: f64, height: f64, colour: [f64; 3], texture| Shape::Cylinder {
            x,
            y,
            radius,
            bottom,
            height,
            capped: true,
            material: Material { colour, texture },
        };
        for p in poses {
            let [x, y] = p.position_m;
            match p.kind {
                MoverKind::Cylinder => {
                    self.shapes.push(part(x, y, p.radius_m, 0.0, p.height_m, [0.3, 0.55, 0.35], Texture::Grain(0.05)));
                }
                MoverKind::Person => {
                    let h = p.height_m;
                    let (hip, shoulder) = (0.52 * h, 0.86 * h);
                    let trousers = [0.15, 0.18, 0.3];
                    for [lx, ly] in p.legs() {
                        self.shapes.push(part(lx, ly, 0.075, 0.0, hip, trousers, Texture::Grain(0.03)));
                    }
                    let shirt = [0.7, 0.25, 0.3];
                    self.shapes.push(part(x, y, 0.8 * p.radius_m, hip, shoulder, shirt, Texture::Grain(0.04)));
                    self.shapes.push(part(x, y, 0.1, shoulder, h, [0.8, 0.62, 0.5], Texture::Plain));
                }
            }
        }
    }
}

impl Renderer {
    /// Puts the arena's movers where `poses` says for the frames drawn from now on.
    pub fn place_movers(&mut self, poses: &[crate::movers::MoverPose]) {
        self.scene.place_movers(poses);
    }

    /// This renderer with the movers placed as `poses` says (a copy that shares the rays,
    /// the noise and the scene's textures; the movers' parts are its own).
    pub fn with_movers(&self, poses: &[crate::movers::MoverPose]) -> Renderer {
        let mut r = self.clone();
        r.place_movers(poses);
        r
    }
}
