//! The car changing during the drive: faults that develop, loads put on board. The MuJoCo
//! model's springs, dampers, tires and load bodies are set to the reference model's car at the
//! start of each hold ([`bumpstop_models::PART_HOLD_S`]), the instants at which
//! `simulate-linear` changes its car too.
//!
//! Each part changes about the design ride height: a spring's reference length and a tire's
//! free length move with its stiffness and with the static load it carries there, a load on
//! board included. The car's equilibrium stays where the reference model linearises it (no
//! sag: as a self-levelling car would), which keeps the two equal at every step.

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
    /// The bodies of the loads put on board during the drive, their masses and roll inertias.
    load_body: Vec<(usize, f64, f64)>,
    cg_height_m: f64,
    current: [CornerParams; 4],
    /// Which of those loads are on board.
    on_board: Vec<bool>,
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
        let load_body = scenario
            .later_loads()
            .enumerate()
            .map(|(k, l)| {
                let name = names::load(k);
                model
                    .name_to_id(MjtObjBase::mjOBJ_BODY, &name)
                    .map(|id| (id, l.mass_kg, l.mass_kg * l.y_m.powi(2)))
                    .ok_or_else(|| missing("body", name))
            })
            .collect::<Result<Vec<_>, _>>()?;
        Ok(Some(Self {
            hold: scenario.part_hold_steps(),
            spring_qpos: spring_joint.map(|j| model.jnt_qposadr()[j] as usize),
            damper_dof: spring_joint.map(|j| model.jnt_dofadr()[j] as usize),
            spring_joint,
            tire_tendon,
            on_board: vec![false; load_body.len()],
            load_body,
            cg_height_m: scenario.vehicle.cg_height_m,
            current: scenario.reference_at(0.0).corners,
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
        let t = scenario.part_time_s(step);
        let corners = scenario.reference_at(t).corners;
        let on_board: Vec<bool> = scenario.later_loads().map(|l| t >= l.start_s).collect();
        if corners == self.current && on_board == self.on_board {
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
        let spring_load_n = scenario.static_spring_forces_n(t);
        self.write(m, &corners, &spring_load_n, &on_board);
        self.spare = Some(data.swap_model(model));
        self.current = corners;
        self.on_board = on_board;
        true
    }

    /// Every part of `corners`, the static spring forces `spring_load_n` and the loads
    /// `on_board` into `m`: the spare may be a hold or more behind.
    fn write(
        &self,
        m: &mut MjModel,
        corners: &[CornerParams; 4],
        spring_load_n: &[f64; 4],
        on_board: &[bool],
    ) {
        for (i, c) in corners.iter().enumerate() {
            let tire_load_n = spring_load_n[i] + c.unsprung_kg * GRAVITY_M_PER_S2;
            m.jnt_stiffness_mut()[self.spring_joint[i]] = c.spring_n_per_m;
            m.qpos_spring_mut()[self.spring_qpos[i]] = -spring_load_n[i] / c.spring_n_per_m;
            m.dof_damping_mut()[self.damper_dof[i]] = c.damper_n_s_per_m;
            m.tendon_stiffness_mut()[self.tire_tendon[i]] = c.tire_n_per_m;
            m.tendon_lengthspring_mut()[self.tire_tendon[i]][0] =
                self.cg_height_m + tire_load_n / c.tire_n_per_m;
        }
        let absent = names::ABSENT_LOAD_KG;
        for (&(body, mass_kg, roll), &on) in self.load_body.iter().zip(on_board) {
            m.body_mass_mut()[body] = if on { mass_kg } else { absent };
            m.body_inertia_mut()[body] =
                [if on { roll.max(absent) } else { absent }, absent, absent];
        }
    }

    /// The parts in effect now.
    pub(crate) fn current(&self) -> &[CornerParams; 4] {
        &self.current
    }
}
