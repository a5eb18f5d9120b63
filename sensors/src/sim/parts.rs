//! Faults that develop during the drive: the MuJoCo model's springs, dampers and tires set to
//! the reference model's car at the start of each hold ([`bumpstop_models::PART_HOLD_S`]), the
//! instants at which `simulate-linear` changes its car too.
//!
//! Each part changes about the design ride height: a spring's reference length and a tire's
//! free length move with its stiffness so that it carries the same static load there. The
//! car's equilibrium stays where the reference model linearises it (no sag), which keeps the two
//! equal at every step.

use std::sync::Arc;

use bumpstop_models::mjcf::names;
use bumpstop_models::vehicle::GRAVITY_M_PER_S2;
use bumpstop_models::{Corner, CornerParams, Scenario};
use mujoco_rs::prelude::*;

use super::SimError;

/// The model's elements a developing fault changes, and the car they hold now.
#[derive(Debug)]
pub(crate) struct Parts {
    hold: usize,
    spring_joint: [usize; 4],
    spring_qpos: [usize; 4],
    damper_dof: [usize; 4],
    tire_tendon: [usize; 4],
    /// Static force on each suspension spring at the design height, N.
    spring_load_n: [f64; 4],
    /// Static force on each tire there, N.
    tire_load_n: [f64; 4],
    cg_height_m: f64,
    current: [CornerParams; 4],
    /// A second copy of the model: the one changed while the other is in use, then swapped in.
    spare: Option<Arc<MjModel>>,
}

impl Parts {
    /// The parts of `scenario`'s car in `model`; `None` when no fault develops during the drive.
    pub(crate) fn new(scenario: &Scenario, model: &MjModel) -> Result<Option<Self>, SimError> {
        if !scenario.has_onsets() {
            return Ok(None);
        }
        let missing = |kind, name: String| SimError::Missing {
            scenario: scenario.name.clone(),
            kind,
            name,
        };
        let mut spring_joint = [0; 4];
        let mut tire_tendon = [0; 4];
        for c in Corner::ALL {
            let (joint, tendon) = (names::suspension(c), names::tire(c));
            spring_joint[c.index()] = model
                .name_to_id(MjtObjBase::mjOBJ_JOINT, &joint)
                .ok_or_else(|| missing("joint", joint))?;
            tire_tendon[c.index()] = model
                .name_to_id(MjtObjBase::mjOBJ_TENDON, &tendon)
                .ok_or_else(|| missing("tendon", tendon))?;
        }
        let v = &scenario.vehicle;
        let current = scenario.reference_at(0.0).corners;
        let spring_load_n = v.static_suspension_forces_n();
        Ok(Some(Self {
            hold: scenario.part_hold_steps(),
            spring_qpos: spring_joint.map(|j| model.jnt_qposadr()[j] as usize),
            damper_dof: spring_joint.map(|j| model.jnt_dofadr()[j] as usize),
            spring_joint,
            tire_tendon,
            spring_load_n,
            tire_load_n: std::array::from_fn(|i| {
                spring_load_n[i] + current[i].unsprung_kg * GRAVITY_M_PER_S2
            }),
            cg_height_m: v.cg_height_m,
            current,
            spare: None,
        }))
    }

    /// Before physics step `step`: at the start of a hold, the parts of the car as it is then.
    /// Returns whether they changed.
    pub(crate) fn update(
        &mut self,
        scenario: &Scenario,
        step: usize,
        data: &mut MjData<Arc<MjModel>>,
    ) -> bool {
        if !step.is_multiple_of(self.hold) {
            return false;
        }
        let corners = scenario.reference_at(scenario.part_time_s(step)).corners;
        if corners == self.current {
            return false;
        }
        let mut model = match self.spare.take() {
            Some(m) => m,
            None => Arc::new(data.model().clone()),
        };
        let m = match Arc::get_mut(&mut model) {
            Some(m) => m,
            None => {
                model = Arc::new(data.model().clone());
                Arc::get_mut(&mut model).expect("a fresh copy has one owner")
            }
        };
        self.write(m, &corners);
        self.spare = Some(data.swap_model(model));
        self.current = corners;
        true
    }

    /// Every part of `corners` into `m`: the spare may be a hold or more behind.
    fn write(&self, m: &mut MjModel, corners: &[CornerParams; 4]) {
        for (i, c) in corners.iter().enumerate() {
            m.jnt_stiffness_mut()[self.spring_joint[i]] = c.spring_n_per_m;
            m.qpos_spring_mut()[self.spring_qpos[i]] = -self.spring_load_n[i] / c.spring_n_per_m;
            m.dof_damping_mut()[self.damper_dof[i]] = c.damper_n_s_per_m;
            m.tendon_stiffness_mut()[self.tire_tendon[i]] = c.tire_n_per_m;
            m.tendon_lengthspring_mut()[self.tire_tendon[i]][0] =
                self.cg_height_m + self.tire_load_n[i] / c.tire_n_per_m;
        }
    }

    /// The parts in effect now.
    pub(crate) fn current(&self) -> &[CornerParams; 4] {
        &self.current
    }
}
