//! The arm's equations of motion: a scene turned into force terms over flat particle arrays,
//! evaluated as `dy/dt = f(y)` on the flat state vector without allocating.
//!
//! [`Dynamics::new`] assembles only the terms a scene needs (a term whose constant is zero is
//! left out, gravity and buoyancy are not evaluated where they cancel, repulsion finds its
//! pairs by a broad phase) and compiles them into kernels specialised to the arm's ladder of
//! node pairs (four compartments at a time, SIMD, the same arithmetic in the same order, so
//! the same results bit for bit as the terms of [`crate::forces`]).
//! [`Dynamics::unpruned`] assembles every term, gravity and buoyancy apart, and repulsion over
//! all pairs, evaluated one item at a time: the reference the fast path is tested against.

mod sparsity;

use crate::bodies::{Bodies, Layout};
use crate::forces::*;
use crate::integrators::{ActionProgress, CoordinateRun, Integrator, OdeSystem, Sparsity};
use crate::kernel::ArmKernel;
use crate::math::{v2, Vec2};
use crate::scene::Scene;

/// The model of one scene: particles, force terms, base and muscle activations.
#[derive(Debug, Clone)]
pub struct Dynamics {
    /// Index layout.
    pub layout: Layout,
    /// Particle scratch arrays of the reference terms ([`compute_forces`]); [`load`] places a
    /// state in them. The compiled kernels keep arrays of their own and read only `active`.
    ///
    /// [`compute_forces`]: Dynamics::compute_forces
    /// [`load`]: Dynamics::load
    pub bodies: Bodies,
    /// Force terms the scene needs, in application order. They describe the assembly and are
    /// what [`compute_forces`](Dynamics::compute_forces) evaluates; [`derivative`] uses the
    /// kernels compiled from them when the model was built, so edit a clone's terms only to
    /// study them one at a time.
    ///
    /// [`derivative`]: OdeSystem::derivative
    pub terms: Vec<ForceTerm>,
    /// The base pair.
    pub base: Base,
    /// Muscle activations, `[dorsal, transversal, ventral]` per compartment, base to tip.
    pub activation: Vec<f64>,
    slots: Vec<usize>,
    kernel: Option<ArmKernel>,
    /// The coordinates of the state vector: `θ`, and `(x, y)` of every slot.
    runs: [CoordinateRun; 2],
}

/// Which terms a model is assembled with.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Assembly {
    /// Only what the scene needs, compiled into kernels.
    Pruned,
    /// Every term, evaluated one item at a time.
    Full,
}

impl Dynamics {
    /// Builds the model of a (validated) scene: the terms it needs, compiled into kernels.
    pub fn new(scene: &Scene) -> Self {
        Self::assemble(scene, Assembly::Pruned)
    }

    /// Builds the model with every force term, whatever its constants: gravity and buoyancy as
    /// two terms everywhere, repulsion over all pairs, each term evaluated one item at a time.
    /// The reference that [`new`](Dynamics::new) is tested against.
    pub fn unpruned(scene: &Scene) -> Self {
        Self::assemble(scene, Assembly::Full)
    }

    /// True when [`derivative`](OdeSystem::derivative) runs the compiled kernels.
    pub fn is_compiled(&self) -> bool {
        self.kernel.is_some()
    }

    /// Runs the copy of the kernels `simd`, or the widest the processor has below it (for
    /// tests).
    #[cfg(test)]
    pub(crate) fn set_simd(&mut self, simd: crate::Simd) {
        if let Some(k) = &mut self.kernel {
            k.set_simd(simd);
        }
    }

    fn assemble(scene: &Scene, assembly: Assembly) -> Self {
        let full = assembly == Assembly::Full;
        let c = scene.compartments();
        // The task's point masses (food) follow the arm's nodes.
        let food = scene.task.bodies();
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
        let food0 = layout.food(0);
        let positions: Vec<Vec2> = (0..layout.particles())
            .map(|i| {
                if i < food0 {
                    let j = i % (c + 1);
                    v2(if i <= c {
                        pairs[j].upper.position
                    } else {
                        pairs[j].lower.position
                    })
                } else {
                    v2(food[i - food0].position)
                }
            })
            .collect();
        let pos = |i: usize| positions[i];
        let parts = TermInputs {
            layout,
            positions: &positions,
            laws,
            constants: &scene.constants,
            variant: scene.variant,
            full,
        };
        let mut terms = Vec::new();
        for assemble in TERMS {
            assemble(&parts, &mut terms);
        }

        let base = Base::new(
            pos(layout.upper(0)),
            pos(layout.lower(0)),
            layout.upper(0),
            layout.lower(0),
            laws.base,
        );
        let kernel = match assembly {
            Assembly::Pruned => ArmKernel::compile(layout, &terms, &mass),
            Assembly::Full => None,
        };
        Dynamics {
            layout,
            bodies: Bodies::new(mass),
            terms,
            base,
            activation: vec![0.0; 3 * c],
            slots: layout.slot_particles(),
            kernel,
            runs: [
                CoordinateRun::block(0, 1, 1),
                CoordinateRun {
                    start: 2,
                    len: 2,
                    period: 4,
                    count: (layout.state_len() - 2) / 4,
                    offset: 2,
                },
            ],
        }
    }

    /// The compiled kernels, if any.
    pub(crate) fn kernel(&self) -> Option<&ArmKernel> {
        self.kernel.as_ref()
    }

    /// Length of the state in the compiled kernels' own layout, when they are compiled (see
    /// [`advance`](Dynamics::advance)).
    pub(crate) fn arrays_len(&self) -> Option<usize> {
        self.kernel.as_ref().map(ArmKernel::arrays_len)
    }

    /// Advances `y` through at most `budget` more integrator steps of the action `(h, steps)`
    /// with `stepper`, with the current activations (see [`Integrator::advance_slice`]). With
    /// `arrays` (a buffer of [`arrays_len`](Dynamics::arrays_len), for a stepper built for
    /// that length) the integrator works on the kernels' own layout, copied in and out once
    /// per slice; it must then update entries one by one (RK4, symplectic Euler), so that
    /// the result is the same bits as in the observation's layout.
    pub(crate) fn advance_slice<I: Integrator>(
        &mut self,
        stepper: &mut I,
        y: &mut [f64],
        arrays: Option<&mut [f64]>,
        (h, steps): (f64, u32),
        progress: &mut ActionProgress,
        budget: u32,
    ) -> bool {
        match (&mut self.kernel, arrays) {
            (Some(kernel), Some(z)) => {
                kernel.observed_to_arrays(y, z);
                kernel.set_activation(&self.activation);
                let mut sys = Arrays {
                    kernel,
                    base: &self.base,
                    active: &self.bodies.active,
                };
                let done = stepper.advance_slice(&mut sys, z, h, steps, progress, budget);
                sys.kernel.arrays_to_observed(z, y);
                done
            }
            _ => stepper.advance_slice(self, y, h, steps, progress, budget),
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

    /// `θ`'s rate is `ω`; each slot `(x, y, vx, vy)` has `x`'s rate in `vx`, `y`'s in `vy`.
    #[inline]
    fn velocity_of(&self, i: usize) -> Option<usize> {
        match i {
            0 => Some(1),
            1 => None,
            i if (i - 2) % 4 < 2 => Some(i + 2),
            _ => None,
        }
    }

    fn coordinate_runs(&self) -> Option<&[CoordinateRun]> {
        Some(&self.runs)
    }

    /// The arm's structure (see [`Layout::jacobian_sparsity`]).
    fn jacobian_sparsity(&self) -> Option<Sparsity> {
        Some(self.layout.jacobian_sparsity())
    }

    fn derivative(&mut self, y: &[f64], dy: &mut [f64]) {
        if let Some(k) = &mut self.kernel {
            return k.derivative(&self.base, &self.bodies.active, &self.activation, y, dy);
        }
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

/// The compiled model on the kernels' own state layout.
struct Arrays<'a> {
    kernel: &'a mut ArmKernel,
    base: &'a Base,
    active: &'a [bool],
}

impl OdeSystem for Arrays<'_> {
    fn dim(&self) -> usize {
        self.kernel.arrays_len()
    }

    #[inline]
    fn velocity_of(&self, i: usize) -> Option<usize> {
        self.kernel.arrays_velocity_of(i)
    }

    fn coordinate_runs(&self) -> Option<&[CoordinateRun]> {
        Some(self.kernel.arrays_coordinates())
    }

    fn derivative(&mut self, z: &[f64], dz: &mut [f64]) {
        self.kernel.derivative_arrays(self.base, self.active, z, dz);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::laws::Variant;
    use crate::scene::ArmGenerator;
    use rand::{Rng, SeedableRng};

    /// Every copy of the kernels this processor can run (portable, AVX2, AVX-512) gives the
    /// same bits on random states and activations, in the observation's layout and in the
    /// kernel's own.
    #[test]
    fn every_kernel_build_agrees_bit_for_bit() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        for name in ["food", "legacy-food", "target", "legacy-target"] {
            let scene = Scene::builtin(name).unwrap();
            run(&scene, &mut rng);
        }
        // Every section fill of the ladder's chunks of four and of eight, in both models.
        for c in 1..=17 {
            for variant in [Variant::Described, Variant::Legacy] {
                let mut arm = ArmGenerator::with_compartments(c).scene();
                arm.variant = variant;
                run(&arm, &mut rng);
            }
        }

        fn run(scene: &Scene, rng: &mut rand_chacha::ChaCha8Rng) {
            let mut a = Dynamics::new(scene);
            assert!(a.is_compiled(), "{}", scene.name);
            let levels: Vec<crate::Simd> = crate::Simd::ALL
                .into_iter()
                .filter(|l| *l <= crate::Simd::supported())
                .collect();
            let mut builds: Vec<Dynamics> = levels
                .iter()
                .map(|l| {
                    let mut b = a.clone();
                    b.set_simd(*l);
                    b
                })
                .collect();
            a.set_simd(crate::Simd::Portable);
            let n = a.dim();
            let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            for _ in 0..200 {
                let y: Vec<f64> = (0..n)
                    .map(|i| {
                        let jitter = rng.gen::<f64>() - 0.5;
                        if i < 2 {
                            jitter
                        } else {
                            (i as f64 * 0.37).sin() * 3.0 + jitter
                        }
                    })
                    .collect();
                for x in a.activation.iter_mut() {
                    *x = rng.gen();
                }
                let mut want = vec![0.0; n];
                a.derivative(&y, &mut want);
                let (base, active) = (a.base, a.bodies.active.clone());
                let arrays = |d: &mut Dynamics| {
                    let k = d.kernel.as_mut().expect("compiled");
                    let mut z = vec![0.0; k.arrays_len()];
                    k.observed_to_arrays(&y, &mut z);
                    k.set_activation(&d.activation);
                    let mut dz = vec![0.0; z.len()];
                    k.derivative_arrays(&base, &active, &z, &mut dz);
                    dz
                };
                let want_arrays = arrays(&mut a);
                assert!(want.iter().chain(&want_arrays).all(|x| x.is_finite()));
                assert!(want_arrays[2..].iter().any(|x| *x != 0.0), "{}", scene.name);
                for (l, b) in levels.iter().zip(builds.iter_mut()) {
                    b.activation.copy_from_slice(&a.activation);
                    let mut got = vec![0.0; n];
                    b.derivative(&y, &mut got);
                    assert_eq!(bits(&got), bits(&want), "{} at {l}", scene.name);
                    let got_arrays = arrays(b);
                    assert_eq!(
                        bits(&got_arrays),
                        bits(&want_arrays),
                        "{} at {l}, kernel layout",
                        scene.name
                    );
                }
            }
        }
    }

    /// The coordinate runs the symplectic Euler method updates by blocks name exactly the
    /// entries `velocity_of` names, in both layouts.
    #[test]
    fn coordinate_runs_are_velocity_of() {
        fn agree(sys: &dyn OdeSystem, what: &str) {
            let runs = sys.coordinate_runs().expect("runs");
            for w in runs.windows(2) {
                let end = w[0].start + (w[0].count - 1) * w[0].period + w[0].len;
                assert!(end <= w[1].start, "{what}: runs in order");
            }
            for i in 0..sys.dim() {
                let by_run = runs.iter().find_map(|r| r.velocity_of(i));
                assert_eq!(by_run, sys.velocity_of(i), "{what}: entry {i}");
            }
        }
        for name in ["food", "target"] {
            let mut d = Dynamics::new(&Scene::builtin(name).unwrap());
            agree(&d, name);
            let base = d.base;
            let active = d.bodies.active.clone();
            let kernel = d.kernel.as_mut().expect("compiled");
            agree(
                &Arrays {
                    kernel,
                    base: &base,
                    active: &active,
                },
                name,
            );
        }
    }
}
