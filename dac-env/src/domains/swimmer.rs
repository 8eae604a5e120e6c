//! swimmer-swimmer6 (`swimmer.xml`, edited: a chain of 5 more segments,
//! their motors and velocity sensors).

use dac_core::env::EnvError;

use crate::dmc::{ObsKeyLen, PaperSet, Task, TaskInfo, TaskRng, obs_len, sim_err};
use crate::randomizers::{randomize_limited_and_rotational_joints, uniform};
use crate::sim::{ObjKind, Sim, to_local, vec3};
use crate::state::{ModelEdit, ModelField};
use crate::tolerance::{Sigmoid, tolerance};
use crate::xml_edit::{self, element};
use xmltree::XMLNode;

/// dm_control's observation keys and their lengths.
const KEYS: &[ObsKeyLen] = &[("joints", 5), ("to_target", 2), ("body_velocities", 18)];

/// Static facts.
pub(crate) const SWIMMER6: TaskInfo = TaskInfo {
    name: "swimmer-swimmer6",
    obs_dim: obs_len(KEYS),
    obs_keys: KEYS,
    sets: &[PaperSet::Table2],
    action_dim: 5,
    n_sub_steps: 15,
    sizes: (8, 8, 5, 0),
};

const N_BODIES: usize = 6;

/// dm_control's `swimmer._make_model(6)`. The trackcom cameras' positions are
/// scaled by n/6 = 1 there, which changes only number formatting, so they are
/// left as they are.
pub(crate) fn edited_xml(original: &str) -> Result<String, EnvError> {
    let mut root = xml_edit::parse(original)?;
    let mut actuator = element("actuator", &[]);
    let mut sensor = element("sensor", &[]);
    let limit = 360.0 / N_BODIES as f64;
    let range = format!("{:?} {:?}", -limit, limit); // "-60.0 60.0", as Python prints it
    // Build the chain innermost first, then nest.
    let mut chain: Option<xmltree::Element> = None;
    for i in (0..N_BODIES - 1).rev() {
        let mut body = element(
            "body",
            &[("name", &format!("segment_{i}")), ("pos", "0 .1 0")],
        );
        body.children.push(XMLNode::Element(element(
            "geom",
            &[("class", "visual"), ("name", &format!("visual_{i}"))],
        )));
        body.children.push(XMLNode::Element(element(
            "geom",
            &[("class", "inertial"), ("name", &format!("inertial_{i}"))],
        )));
        body.children.push(XMLNode::Element(element(
            "site",
            &[("name", &format!("site_{i}"))],
        )));
        body.children.push(XMLNode::Element(element(
            "joint",
            &[("name", &format!("joint_{i}")), ("range", &range)],
        )));
        if let Some(inner) = chain.take() {
            body.children.push(XMLNode::Element(inner));
        }
        chain = Some(body);
    }
    for i in 0..N_BODIES - 1 {
        let (joint, site) = (format!("joint_{i}"), format!("site_{i}"));
        actuator.children.push(XMLNode::Element(element(
            "motor",
            &[("name", &format!("motor_{i}")), ("joint", &joint)],
        )));
        sensor.children.push(XMLNode::Element(element(
            "velocimeter",
            &[("name", &format!("velocimeter_{i}")), ("site", &site)],
        )));
        sensor.children.push(XMLNode::Element(element(
            "gyro",
            &[("name", &format!("gyro_{i}")), ("site", &site)],
        )));
    }
    let head = xml_edit::find_mut(&mut root, "body", "head")
        .ok_or_else(|| EnvError::Other("swimmer.xml has no body \"head\"".into()))?;
    if let Some(chain) = chain {
        head.children.push(XMLNode::Element(chain));
    }
    root.children.push(XMLNode::Element(actuator));
    root.children.push(XMLNode::Element(sensor));
    xml_edit::write(&root)
}

pub(crate) struct Swimmer {
    head: usize,
    nose: usize,
    target: usize,
    target_light: usize,
    edits: [ModelEdit; 2],
}

impl Swimmer {
    pub(crate) fn load() -> Result<(Sim, Self), EnvError> {
        let xml = edited_xml(&super::read_suite("swimmer.xml")?)?;
        let sim = super::load_edited("swimmer.xml", &xml)?;
        if sim.nsensordata() != 48 {
            return Err(EnvError::Other(format!(
                "swimmer6: edited model has {} sensor values, expected 48",
                sim.nsensordata()
            )));
        }
        let target = sim.id(ObjKind::Geom, "target").map_err(sim_err)?;
        let target_light = sim.id(ObjKind::Light, "target_light").map_err(sim_err)?;
        let task = Swimmer {
            head: sim.id(ObjKind::Body, "head").map_err(sim_err)?,
            nose: sim.id(ObjKind::Geom, "nose").map_err(sim_err)?,
            target,
            target_light,
            edits: [
                ModelEdit {
                    field: ModelField::GeomPos,
                    id: target,
                    name: "target",
                },
                ModelEdit {
                    field: ModelField::LightPos,
                    id: target_light,
                    name: "target_light",
                },
            ],
        };
        Ok((sim, task))
    }

    fn nose_to_target(&self, sim: &Sim) -> [f64; 2] {
        let t = vec3(sim.geom_xpos(), self.target);
        let n = vec3(sim.geom_xpos(), self.nose);
        let v = to_local(
            sim.xmat(),
            self.head,
            [t[0] - n[0], t[1] - n[1], t[2] - n[2]],
        );
        [v[0], v[1]]
    }
}

impl Task for Swimmer {
    fn initialize_episode(&mut self, sim: &mut Sim, rng: &mut TaskRng) -> Result<(), EnvError> {
        randomize_limited_and_rotational_joints(sim, rng);
        let close = uniform(rng, 0.0, 1.0) < 0.2;
        let b = if close { 0.3 } else { 2.0 };
        let x = uniform(rng, -b, b);
        let y = uniform(rng, -b, b);
        let (t, l) = (self.target, self.target_light);
        sim.geom_pos_mut()[3 * t] = x;
        sim.geom_pos_mut()[3 * t + 1] = y;
        sim.light_pos_mut()[3 * l] = x;
        sim.light_pos_mut()[3 * l + 1] = y;
        Ok(())
    }

    fn observe(&self, sim: &Sim, out: &mut [f64]) {
        out[..5].copy_from_slice(&sim.qpos()[3..8]);
        out[5..7].copy_from_slice(&self.nose_to_target(sim));
        let s = sim.sensordata();
        for k in 0..6 {
            let b = 12 + 6 * k;
            out[7 + 3 * k] = s[b];
            out[8 + 3 * k] = s[b + 1];
            out[9 + 3 * k] = s[b + 5];
        }
    }

    fn reward(&self, sim: &Sim) -> f64 {
        let size = sim.geom_size()[3 * self.target];
        let d = self.nose_to_target(sim);
        let dist = (d[0] * d[0] + d[1] * d[1]).sqrt();
        tolerance(dist, 0.0, size, 5.0 * size, Sigmoid::LongTail, 0.1)
    }

    fn model_edits(&self) -> &[ModelEdit] {
        &self.edits
    }
}
