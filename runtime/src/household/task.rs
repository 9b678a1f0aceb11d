//! Task types, goals, splits and the deterministic task generator.
//!
//! A task is a function of `(split, index)` only: the same pair always yields
//! the same layout, objects and goal, whatever the training seed. Splits differ
//! in which *layouts*, *object types* and *task types* they draw from:
//!
//! | split        | task types                 | layouts        | object types | seeds |
//! |--------------|----------------------------|----------------|--------------|-------|
//! | `train`      | seen (4)                   | seen pool      | seen         | own   |
//! | `validation` | seen                       | seen pool      | seen         | own   |
//! | `L0`         | seen                       | seen pool      | seen         | own   |
//! | `L1`         | seen                       | unseen, larger | unseen       | own   |
//! | `L2`         | held out: cool, pick two   | seen pool      | seen         | own   |

use std::fmt;
use std::str::FromStr;

use rand::seq::{IndexedRandom, SliceRandom};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::seed::splitmix;

use super::world::{
    FRIDGE, MICROWAVE, Object, Place, Process, RECEP_KINDS, Receptacle, SINKBASIN, World,
};

/// The six task types, as in ALFWorld.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TaskType {
    /// Put an object of type T in/on a receptacle of kind K.
    PickAndPlace,
    /// Clean a T, then put it in/on a K.
    CleanAndPlace,
    /// Heat a T, then put it in/on a K.
    HeatAndPlace,
    /// Cool a T, then put it in/on a K.
    CoolAndPlace,
    /// Look at a T under the desk lamp (while holding it).
    ExamineInLight,
    /// Put two objects of type T in/on a K.
    PickTwoAndPlace,
}

impl TaskType {
    /// Every task type.
    pub const ALL: [TaskType; 6] = [
        TaskType::PickAndPlace,
        TaskType::CleanAndPlace,
        TaskType::HeatAndPlace,
        TaskType::CoolAndPlace,
        TaskType::ExamineInLight,
        TaskType::PickTwoAndPlace,
    ];
    /// Types trained on (train, validation, L0, L1).
    pub const SEEN: [TaskType; 4] = [
        TaskType::PickAndPlace,
        TaskType::CleanAndPlace,
        TaskType::HeatAndPlace,
        TaskType::ExamineInLight,
    ];
    /// The names of [`TaskType::SEEN`], in that order: the families
    /// leave-one-family-out validation rotates over.
    pub const SEEN_NAMES: [&'static str; 4] = [
        TaskType::SEEN[0].name(),
        TaskType::SEEN[1].name(),
        TaskType::SEEN[2].name(),
        TaskType::SEEN[3].name(),
    ];
    /// Types held out for L2: never trained on.
    pub const HELD_OUT: [TaskType; 2] = [TaskType::CoolAndPlace, TaskType::PickTwoAndPlace];

    /// The name files use (`pick_and_place`; the serde name).
    pub const fn name(self) -> &'static str {
        match self {
            TaskType::PickAndPlace => "pick_and_place",
            TaskType::CleanAndPlace => "clean_and_place",
            TaskType::HeatAndPlace => "heat_and_place",
            TaskType::CoolAndPlace => "cool_and_place",
            TaskType::ExamineInLight => "examine_in_light",
            TaskType::PickTwoAndPlace => "pick_two_and_place",
        }
    }

    /// The goal's process, if the object must be changed first.
    pub fn process(self) -> Option<Process> {
        match self {
            TaskType::CleanAndPlace => Some(Process::Clean),
            TaskType::HeatAndPlace => Some(Process::Heat),
            TaskType::CoolAndPlace => Some(Process::Cool),
            TaskType::ExamineInLight => Some(Process::Light),
            TaskType::PickAndPlace | TaskType::PickTwoAndPlace => None,
        }
    }

    /// How many objects must end up in a target receptacle (0: none, the task
    /// ends with the process itself).
    pub fn place_count(self) -> usize {
        match self {
            TaskType::ExamineInLight => 0,
            TaskType::PickTwoAndPlace => 2,
            _ => 1,
        }
    }
}

/// Which set of tasks to draw from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Split {
    /// Training tasks (an unbounded stream).
    #[serde(rename = "train")]
    Train,
    /// Seen types and layouts, its own seeds: the score DERL's outer loop optimises.
    #[serde(rename = "validation")]
    Validation,
    /// Test: seen task types and layouts, unseen seeds.
    L0,
    /// Test: unseen layouts and object types, seen task types.
    L1,
    /// Test: task types never trained on.
    L2,
}

impl Split {
    /// The held-out test splits, in report order.
    pub const TESTS: [Split; 3] = [Split::L0, Split::L1, Split::L2];

    /// The name used on the command line and in files.
    pub fn name(self) -> &'static str {
        match self {
            Split::Train => "train",
            Split::Validation => "validation",
            Split::L0 => "L0",
            Split::L1 => "L1",
            Split::L2 => "L2",
        }
    }

    fn salt(self) -> u64 {
        match self {
            Split::Train => 0x7472_6169_6e00_0001,
            Split::Validation => 0x7661_6c69_6400_0002,
            Split::L0 => 0x4c30_0000_0000_0003,
            Split::L1 => 0x4c31_0000_0000_0004,
            Split::L2 => 0x4c32_0000_0000_0005,
        }
    }
}

impl fmt::Display for Split {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Split {
    type Err = String;
    fn from_str(s: &str) -> Result<Split, String> {
        match s {
            "train" => Ok(Split::Train),
            "validation" | "val" => Ok(Split::Validation),
            "L0" | "l0" => Ok(Split::L0),
            "L1" | "l1" => Ok(Split::L1),
            "L2" | "l2" => Ok(Split::L2),
            _ => Err(format!(
                "unknown split `{s}`; expected one of train, validation, L0, L1, L2"
            )),
        }
    }
}

/// What the agent must achieve.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct Goal {
    /// The task type.
    pub task: TaskType,
    /// The object type the goal is about.
    pub object: &'static str,
    /// Receptacle kind (index into [`RECEP_KINDS`]) the object must end in;
    /// `None` for examine tasks.
    pub target: Option<usize>,
}

impl Goal {
    /// The process the goal objects need before they count.
    pub fn process(&self) -> Option<Process> {
        self.task.process()
    }

    /// Whether object `o` of `world` is of the goal type and has the required state.
    pub fn ready(&self, world: &World, o: usize) -> bool {
        let ob = &world.objects[o];
        ob.ty == self.object && self.process().is_none_or(|p| ob.has(p))
    }

    /// Whether object `o` is ready and lies in a target receptacle.
    pub fn placed(&self, world: &World, o: usize) -> bool {
        match (self.target, world.objects[o].place) {
            (Some(k), Place::In(r)) => world.receptacles[r].kind == k && self.ready(world, o),
            _ => false,
        }
    }

    /// Number of objects placed so far.
    pub fn placed_count(&self, world: &World) -> usize {
        (0..world.objects.len())
            .filter(|&o| self.placed(world, o))
            .count()
    }

    /// Whether the goal holds.
    pub fn achieved(&self, world: &World) -> bool {
        match self.task.place_count() {
            0 => world
                .objects
                .iter()
                .any(|o| o.ty == self.object && o.examined),
            n => self.placed_count(world) >= n,
        }
    }

    /// The goal as the player reads it.
    pub fn text(&self) -> String {
        let t = self.object;
        let k = self.target.map_or("", |k| RECEP_KINDS[k].name);
        match self.task {
            TaskType::PickAndPlace => format!("put a {t} in/on a {k}"),
            TaskType::CleanAndPlace => format!("put a clean {t} in/on a {k}"),
            TaskType::HeatAndPlace => format!("put a hot {t} in/on a {k}"),
            TaskType::CoolAndPlace => format!("put a cool {t} in/on a {k}"),
            TaskType::ExamineInLight => format!("look at a {t} under the desklamp"),
            TaskType::PickTwoAndPlace => format!("put two {t}s in/on a {k}"),
        }
    }
}

/// A generated task: the initial world and the goal.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Task {
    /// Split it was drawn from.
    pub split: Split,
    /// Index within the split.
    pub index: u64,
    /// The world at the start of the episode.
    pub world: World,
    /// What to achieve.
    pub goal: Goal,
}

/// Object types of the seen pool (train, validation, L0, L2).
const SEEN_OBJECTS: &[&str] = &[
    "apple",
    "mug",
    "plate",
    "knife",
    "book",
    "potato",
    "cellphone",
    "bowl",
    "tomato",
    "spoon",
    "keychain",
    "egg",
];
/// Object types only L1 uses.
const UNSEEN_OBJECTS: &[&str] = &[
    "pear",
    "cup",
    "fork",
    "lettuce",
    "remote",
    "pencil",
    "bread",
    "pan",
    "creditcard",
    "vase",
];

/// Number of layouts in the seen pool.
const SEEN_LAYOUTS: u64 = 32;

/// The deterministic seed of task `index` of `split`.
fn task_seed(split: Split, index: u64) -> u64 {
    splitmix(split.salt() ^ splitmix(index))
}

/// Builds the receptacles of a layout. Seen layouts have 11 to 14 receptacles;
/// unseen ones (L1) 13 to 16 with their own seeds.
fn layout(id: u64, unseen: bool) -> Vec<Receptacle> {
    let mut rng = ChaCha8Rng::seed_from_u64(splitmix(0x6c61_796f_7574 ^ splitmix(id)));
    let n_extra = if unseen {
        rng.random_range(9..=12)
    } else {
        rng.random_range(7..=10)
    };
    // The three appliances and a host for the lamp are in every layout, so
    // every task type can be generated in every layout.
    let mut kinds = vec![FRIDGE, MICROWAVE, SINKBASIN, 5 /* sidetable */];
    let plain: Vec<usize> = (0..RECEP_KINDS.len())
        .filter(|&k| RECEP_KINDS[k].target)
        .collect();
    for _ in 0..n_extra {
        kinds.push(*plain.choose(&mut rng).expect("non-empty"));
    }
    kinds.shuffle(&mut rng);
    let mut counts = vec![0u32; RECEP_KINDS.len()];
    let mut lamp_placed = false;
    kinds
        .into_iter()
        .map(|kind| {
            counts[kind] += 1;
            let lamp = kind == 5 && !lamp_placed;
            lamp_placed |= lamp;
            Receptacle {
                kind,
                number: counts[kind],
                open: !RECEP_KINDS[kind].openable,
                lamp,
            }
        })
        .collect()
}

/// Generates task `index` of `split`. Deterministic; never fails.
pub fn generate(split: Split, index: u64) -> Task {
    let mut rng = ChaCha8Rng::seed_from_u64(task_seed(split, index));
    let (receptacles, pool) = match split {
        Split::L1 => (
            layout(1_000_000 + rng.random_range(0..1_000_000), true),
            UNSEEN_OBJECTS,
        ),
        _ => (
            layout(rng.random_range(0..SEEN_LAYOUTS), false),
            SEEN_OBJECTS,
        ),
    };
    let task = match split {
        Split::L2 => *TaskType::HELD_OUT.choose(&mut rng).expect("non-empty"),
        _ => *TaskType::SEEN.choose(&mut rng).expect("non-empty"),
    };
    let object = *pool.choose(&mut rng).expect("non-empty");
    let target = (task.place_count() > 0).then(|| {
        let present: Vec<usize> = receptacles
            .iter()
            .map(|r| r.kind)
            .filter(|&k| RECEP_KINDS[k].target)
            .collect();
        *present
            .choose(&mut rng)
            .expect("layouts have target receptacles")
    });
    // Goal objects start anywhere but in a target receptacle, so no task is
    // solved at step 0. Closed receptacles are preferred: finding things is
    // most of the work, as in ALFWorld.
    let start_spots: Vec<usize> = (0..receptacles.len())
        .filter(|&r| Some(receptacles[r].kind) != target && !receptacles[r].lamp)
        .collect();
    let closed_spots: Vec<usize> = start_spots
        .iter()
        .copied()
        .filter(|&r| RECEP_KINDS[receptacles[r].kind].openable)
        .collect();
    let n_goal = task.place_count().max(1);
    let mut objects = Vec::new();
    let mut numbers = std::collections::HashMap::<&str, u32>::new();
    let mut add = |objects: &mut Vec<Object>, ty: &'static str, r: usize| {
        let n = numbers.entry(ty).or_insert(0);
        *n += 1;
        objects.push(Object {
            ty,
            number: *n,
            place: Place::In(r),
            clean: false,
            hot: false,
            cold: false,
            examined: false,
        });
    };
    for _ in 0..n_goal {
        let spots = if !closed_spots.is_empty() && rng.random_bool(0.9) {
            &closed_spots
        } else {
            &start_spots
        };
        let r = *spots.choose(&mut rng).expect("non-empty");
        add(&mut objects, object, r);
    }
    // Distractors: other types, anywhere (a distractor in a target receptacle
    // is harmless, it is not of the goal type).
    let n_distract = rng.random_range(5..=9);
    for _ in 0..n_distract {
        let ty = loop {
            let t = *pool.choose(&mut rng).expect("non-empty");
            if t != object {
                break t;
            }
        };
        let r = loop {
            let r = rng.random_range(0..receptacles.len());
            if !receptacles[r].lamp {
                break r;
            }
        };
        add(&mut objects, ty, r);
    }
    // Shuffle so the goal objects are not always the first object ids; the
    // admissible list orders `take` actions by object id.
    objects.shuffle(&mut rng);
    Task {
        split,
        index,
        world: World::new(receptacles, objects),
        goal: Goal {
            task,
            object,
            target,
        },
    }
}
