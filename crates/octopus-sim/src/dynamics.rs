//! The arm's equations of motion: a scene turned into force terms over flat particle arrays,
//! evaluated as `dy/dt = f(y)` on the flat state vector without allocating.

use crate::bodies::{Bodies, Layout};
use crate::forces::*;
use crate::integrators::OdeSystem;
use crate::laws::{FrictionLaw, MuscleLaw};
use crate::math::{quad_area, v2};
use crate::scene::{Scene, TaskSpec};

/// The model of one scene: particles, force terms, base and muscle activations.
#[derive(Debug, Clone)]
pub struct Dynamics {
    /// Index layout.
    pub layout: Layout,
    /// Particle scratch arrays.
    pub bodies: Bodies,
    /// Force terms the scene needs, in application order.
    pub terms: Vec<ForceTerm>,
    /// The base pair.
    pub base: Base,
    /// Muscle activations, `[dorsal, transversal, ventral]` per compartment, base to tip.
    pub activation: Vec<f64>,
    slots: Vec<usize>,
}

impl Dynamics {
    /// Builds the model of a (validated) scene.
    pub fn new(scene: &Scene) -> Self {
        let c = scene.compartments();
        let food: &[crate::scene::Food] = match &scene.task {
            TaskSpec::Food(f) => &f.food,
            TaskSpec::Target(_) => &[],
        };
        let layout = Layout {
            compartments: c,
            food: food.len(),
        };
        let pairs = &scene.arm.pairs;
        let mut mass = vec![0.0; layout.particles()];
        for (j, p) in pairs.iter().enumerate() {
            mass[layout.upper(j)] = p.upper.mass;
            mass[layout.lower(j)] = p.lower.mass;
        }
        for (k, f) in food.iter().enumerate() {
            mass[layout.food(k)] = f.mass;
        }
        let laws = scene.resolved_laws();
        let k = &scene.constants;
        let pos = |i: usize| {
            if i < layout.food(0) {
                let j = i % (c + 1);
                v2(if i <= c {
                    pairs[j].upper.position
                } else {
                    pairs[j].lower.position
                })
            } else {
                v2(food[i - layout.food(0)].position)
            }
        };

        let mut terms = Vec::new();
        let compartments: Vec<Compartment> = (1..=c)
            .map(|j| {
                let corners = [
                    layout.upper(j - 1),
                    layout.upper(j),
                    layout.lower(j),
                    layout.lower(j - 1),
                ];
                let [d, dt, tv, v] = corners.map(pos);
                Compartment {
                    corners,
                    desired_area: quad_area(d, dt, tv, v),
                }
            })
            .collect();
        if k.pressure != 0.0 {
            terms.push(ForceTerm::Pressure(Pressure {
                law: laws.pressure,
                k: k.pressure,
                compartments,
            }));
        }

        let mut muscles = Vec::with_capacity(3 * c);
        for j in 1..=c {
            let width = (pos(layout.upper(j)) - pos(layout.lower(j))).norm();
            let ends = [
                (layout.upper(j - 1), layout.upper(j), true),
                (layout.upper(j), layout.lower(j), false),
                (layout.lower(j), layout.lower(j - 1), true),
            ];
            for (m, (a, b, longitudinal)) in ends.into_iter().enumerate() {
                let rest = (pos(b) - pos(a)).norm();
                let coeff = match laws.muscle {
                    MuscleLaw::Plain => {
                        MuscleCoefficients::plain(k.muscle_active, k.muscle_passive)
                    }
                    MuscleLaw::ScaledDamped => MuscleCoefficients::legacy(
                        [k.muscle_active, k.muscle_passive, k.muscle_damping],
                        longitudinal,
                        rest,
                        width,
                    ),
                };
                muscles.push(Muscle {
                    a,
                    b,
                    rest,
                    action: 3 * (j - 1) + m,
                    k: coeff,
                });
            }
        }
        terms.push(ForceTerm::Muscles(Muscles {
            min_length: k.muscle_min_length,
            muscles,
        }));

        match laws.friction {
            FrictionLaw::Isotropic if k.fluid_friction != 0.0 => {
                terms.push(ForceTerm::IsotropicFriction(IsotropicFriction {
                    k: k.fluid_friction,
                    particles: (0..layout.particles()).collect(),
                }))
            }
            FrictionLaw::Anisotropic
                if k.friction_tangential != 0.0 || k.friction_perpendicular != 0.0 =>
            {
                let arm = (1..=c)
                    .flat_map(|j| {
                        [
                            (layout.upper(j), layout.upper(j - 1)),
                            (layout.lower(j), layout.lower(j - 1)),
                        ]
                    })
                    .collect();
                terms.push(ForceTerm::AnisotropicFriction(AnisotropicFriction {
                    k_t: k.friction_tangential,
                    k_n: k.friction_perpendicular,
                    arm,
                    food: (0..layout.food).map(|f| layout.food(f)).collect(),
                }))
            }
            _ => {}
        }
        if k.repulsion_constant != 0.0 {
            terms.push(ForceTerm::Repulsion(Repulsion::new(
                k.repulsion_constant,
                k.repulsion_power,
                k.repulsion_threshold,
            )));
        }
        if k.gravity != 0.0 {
            terms.push(ForceTerm::Gravity(Gravity { g: k.gravity }));
            terms.push(ForceTerm::Buoyancy(Buoyancy {
                g: k.gravity,
                surface: k.surface_level,
            }));
        }

        let base = Base::new(
            pos(layout.upper(0)),
            pos(layout.lower(0)),
            layout.upper(0),
            layout.lower(0),
            laws.base,
        );
        Dynamics {
            layout,
            bodies: Bodies::new(mass),
            terms,
            base,
            activation: vec![0.0; 3 * c],
            slots: layout.slot_particles(),
        }
    }

    /// Writes the state vector into the particle arrays (placing the base from `(θ, ω)`).
    pub fn load(&mut self, y: &[f64]) {
        self.base.place(y[0], y[1], &mut self.bodies);
        for (s, &i) in self.slots.iter().enumerate() {
            let o = 2 + 4 * s;
            self.bodies.pos[i].x = y[o];
            self.bodies.pos[i].y = y[o + 1];
            self.bodies.vel[i].x = y[o + 2];
            self.bodies.vel[i].y = y[o + 3];
        }
    }

    /// Computes every force for the currently loaded state.
    pub fn compute_forces(&mut self) {
        self.bodies.force.fill(nalgebra::Vector2::zeros());
        for t in &mut self.terms {
            t.apply(&mut self.bodies, &self.activation);
        }
    }
}

impl OdeSystem for Dynamics {
    fn dim(&self) -> usize {
        self.layout.state_len()
    }

    fn derivative(&mut self, y: &[f64], dy: &mut [f64]) {
        self.load(y);
        self.compute_forces();
        let b = &self.bodies;
        dy[0] = y[1];
        dy[1] = self.base.angular_acceleration(b);
        for (s, &i) in self.slots.iter().enumerate() {
            let o = 2 + 4 * s;
            if b.active[i] {
                dy[o] = y[o + 2];
                dy[o + 1] = y[o + 3];
                dy[o + 2] = b.force[i].x * b.inv_mass[i];
                dy[o + 3] = b.force[i].y * b.inv_mass[i];
            } else {
                dy[o..o + 4].fill(0.0);
            }
        }
    }
}
