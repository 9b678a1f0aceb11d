//! Task families, goals, splits and the deterministic task generator.
//!
//! A task is a function of `(split, index)` only. Splits differ in which
//! *families*, *layouts*, *objects* and *thresholds* they draw from:
//!
//! | split        | families                   | layouts               | objects, thresholds |
//! |--------------|----------------------------|-----------------------|---------------------|
//! | `train`      | seen (4)                   | seen pool (32)        | seen                |
//! | `validation` | seen                       | seen pool             | seen                |
//! | `L0`         | seen                       | seen pool             | seen                |
//! | `L1`         | seen                       | unseen, larger, deeper| unseen              |
//! | `L2`         | held out: conductivity, paint mixing | seen pool   | seen                |

use rand::seq::{IndexedRandom, SliceRandom};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::world::{Appliance, Colour, Kind, Object, Phase, Place, Substance, World};
use crate::seed::splitmix;

/// The six task families, after ScienceWorld's.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Family {
    /// Melt, boil or freeze a substance with the right appliance.
    ChangeState,
    /// Measure an object's temperature and sort it by a threshold.
    MeasureTemperature,
    /// Test an object in the circuit and sort it by conductivity.
    Conductivity,
    /// Mix two primary paints into a secondary colour.
    PaintMixing,
    /// Grow a plant: soil and a seed in a pot, water, wait.
    GrowPlant,
    /// Find a living (or non-living) thing and put it in a box.
    FindLiving,
}

impl Family {
    /// Every family.
    pub const ALL: [Family; 6] = [
        Family::ChangeState,
        Family::MeasureTemperature,
        Family::Conductivity,
        Family::PaintMixing,
        Family::GrowPlant,
        Family::FindLiving,
    ];
    /// Trained on (train, validation, L0, L1).
    pub const SEEN: [Family; 4] = [
        Family::ChangeState,
        Family::MeasureTemperature,
        Family::GrowPlant,
        Family::FindLiving,
    ];
    /// The names of [`Family::SEEN`], in that order: the families
    /// leave-one-family-out validation rotates over.
    pub const SEEN_NAMES: [&'static str; 4] = [
        Family::SEEN[0].name(),
        Family::SEEN[1].name(),
        Family::SEEN[2].name(),
        Family::SEEN[3].name(),
    ];
    /// Held out for L2.
    pub const HELD_OUT: [Family; 2] = [Family::Conductivity, Family::PaintMixing];

    /// The name files use.
    pub const fn name(self) -> &'static str {
        match self {
            Family::ChangeState => "change_state",
            Family::MeasureTemperature => "measure_temperature",
            Family::Conductivity => "conductivity",
            Family::PaintMixing => "paint_mixing",
            Family::GrowPlant => "grow_plant",
            Family::FindLiving => "find_living",
        }
    }
}

/// Which variants a split draws.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Tier {
    /// Seen families, layouts and objects (train, validation, L0).
    Seen,
    /// Seen families, unseen layouts, objects and thresholds (L1).
    Unseen,
    /// Held-out families, seen layouts and objects (L2).
    HeldOut,
}

/// What the agent must achieve. Indices are object ids of the task's world.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct Goal {
    /// The family.
    pub family: Family,
    /// The object the task is about (substance, object to measure or test,
    /// seed); `None` for paint mixing (its result does not exist yet) and
    /// find-living (any thing of the right kind).
    pub target: Option<usize>,
    /// The state of matter to reach (change of state).
    pub phase: Phase,
    /// The temperature threshold in °C (measure).
    pub threshold: i32,
    /// The answer boxes: measure `[above, below]`; conductivity
    /// `[conductive, not]`; find-living `[the box, unused]`.
    pub boxes: [usize; 2],
    /// The colour to make (paint mixing).
    pub colour: Colour,
    /// What goes into the vessel: paints (mixing), soil and seed (growing).
    pub ingredients: Vec<usize>,
    /// The vessel: bowl (mixing), pot (growing).
    pub vessel: Option<usize>,
    /// The appliance: stove or freezer (change of state), circuit (conductivity).
    pub device: Option<usize>,
    /// The tool: thermometer (measure), watering can (growing).
    pub tool: Option<usize>,
    /// Find a living thing (else a non-living one).
    pub alive: bool,
}

impl Goal {
    /// Whether focusing on object `o` declares the right object.
    pub fn focus_ok(&self, w: &World, o: usize) -> bool {
        match self.family {
            Family::PaintMixing => w.objects[o].kind == Kind::Paint(self.colour),
            Family::FindLiving => {
                w.objects[o].kind == Kind::Item && w.objects[o].alive == self.alive
            }
            _ => self.target == Some(o),
        }
    }

    /// The box the target truly belongs in (measure, conductivity, find-living).
    pub fn right_box(&self, w: &World) -> Option<usize> {
        let t = self.target;
        match self.family {
            Family::MeasureTemperature => {
                t.map(|t| self.boxes[usize::from(w.objects[t].temp <= self.threshold)])
            }
            Family::Conductivity => t.map(|t| self.boxes[usize::from(!w.objects[t].conductive)]),
            Family::FindLiving => Some(self.boxes[0]),
            _ => None,
        }
    }

    /// The box the agent *knows* the target belongs in: after measuring or
    /// testing it (find-living: from the start).
    pub fn known_box(&self, w: &World) -> Option<usize> {
        match self.family {
            Family::MeasureTemperature => self.target.filter(|&t| w.measured[t])?,
            Family::Conductivity => self.target.filter(|&t| w.tested[t])?,
            Family::FindLiving => return Some(self.boxes[0]),
            _ => return None,
        };
        self.right_box(w)
    }

    /// The objects that still have to be moved, each with where it must go
    /// next (`None`: into the agent's hands), written into `out` (cleared
    /// first). A function of the world only: callers that play from the
    /// agent's knowledge filter by [`World::seen`].
    pub fn needs(&self, w: &World, out: &mut Vec<(usize, Option<usize>)>) {
        out.clear();
        let at = |o: usize, c: usize| w.objects[o].place == Place::In(c);
        match self.family {
            Family::ChangeState => {
                if let (Some(t), Some(d)) = (self.target, self.device)
                    && !at(t, d)
                {
                    out.push((t, Some(d)));
                }
            }
            Family::MeasureTemperature => {
                let Some(t) = self.target else { return };
                if !w.measured[t] {
                    if let Some(tool) = self.tool
                        && w.objects[tool].place != Place::Inventory
                    {
                        out.push((tool, None));
                    }
                } else if let Some(b) = self.right_box(w)
                    && !at(t, b)
                {
                    out.push((t, Some(b)));
                }
            }
            Family::Conductivity => {
                let Some(t) = self.target else { return };
                if !w.tested[t] {
                    if let Some(d) = self.device
                        && !at(t, d)
                    {
                        out.push((t, Some(d)));
                    }
                } else if let Some(b) = self.right_box(w)
                    && !at(t, b)
                {
                    out.push((t, Some(b)));
                }
            }
            Family::PaintMixing => {
                let mixed = (0..w.objects.len()).any(|o| {
                    w.objects[o].place != Place::Gone
                        && w.objects[o].kind == Kind::Paint(self.colour)
                });
                if let Some(v) = self.vessel
                    && !mixed
                {
                    for &i in &self.ingredients {
                        if !at(i, v) {
                            out.push((i, Some(v)));
                        }
                    }
                }
            }
            Family::GrowPlant => {
                if let Some(v) = self.vessel {
                    for &i in &self.ingredients {
                        if !at(i, v) {
                            out.push((i, Some(v)));
                        }
                    }
                    if let Some(can) = self.tool
                        && !w.objects[v].watered
                        && w.objects[can].place != Place::Inventory
                    {
                        out.push((can, None));
                    }
                }
            }
            Family::FindLiving => {
                if let Some(f) = w.focus.filter(|&f| self.focus_ok(w, f))
                    && !at(f, self.boxes[0])
                {
                    out.push((f, Some(self.boxes[0])));
                }
            }
        }
    }

    /// Whether the task asks to sort into one of two boxes.
    pub fn sorts(&self) -> bool {
        matches!(
            self.family,
            Family::MeasureTemperature | Family::Conductivity
        )
    }

    /// The goal as the player reads it.
    pub fn text(&self, w: &World) -> String {
        let n = |o: Option<usize>| o.map_or(String::new(), |o| w.objects[o].name.clone());
        let b = |i: usize| w.objects[self.boxes[i]].name.clone();
        match self.family {
            Family::ChangeState => format!(
                "Your task is to {} {}. First, focus on the substance. Then, take actions that will cause it to change its state of matter to {}.",
                match self.phase {
                    Phase::Solid => "freeze",
                    Phase::Liquid => "melt",
                    Phase::Gas => "boil",
                },
                n(self.target),
                self.phase.name()
            ),
            Family::MeasureTemperature => format!(
                "Your task is to measure the temperature of the {}. First, focus on it. If its temperature is above {} degrees celsius, place it in the {}. If it is below, place it in the {}.",
                n(self.target),
                self.threshold,
                b(0),
                b(1)
            ),
            Family::Conductivity => format!(
                "Your task is to determine if the {} is electrically conductive. First, focus on it. If it is conductive, place it in the {}. If it is not, place it in the {}.",
                n(self.target),
                b(0),
                b(1)
            ),
            Family::PaintMixing => format!(
                "Your task is to use chemistry to create {} paint. When you are done, focus on the {} paint.",
                self.colour.name(),
                self.colour.name()
            ),
            Family::GrowPlant => format!(
                "Your task is to grow a plant from the {}. First, focus on the seed. Then, make changes to the environment that grow the plant.",
                n(self.target)
            ),
            Family::FindLiving => format!(
                "Your task is to find a(n) {} thing. First, focus on the thing. Then, move it to the {} in the {}.",
                if self.alive { "living" } else { "non-living" },
                b(0),
                w.room_of(self.boxes[0]).map_or("?", |r| w.rooms[r])
            ),
        }
    }
}

/// A generated task: the initial world and the goal.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Task {
    /// Split name.
    pub split: &'static str,
    /// Index within the split.
    pub index: u64,
    /// The world at the start.
    pub world: World,
    /// What to achieve.
    pub goal: Goal,
}

/// Layouts of the seen pool.
const SEEN_LAYOUTS: u64 = 32;

/// `(name, melting point, boiling point, starting temperature)`.
type SubstanceSpec = (&'static str, i32, i32, i32);

const SEEN_SUBSTANCES: &[SubstanceSpec] = &[
    ("water", 0, 100, 20),
    ("ice", 0, 100, -10),
    ("chocolate", 35, 400, 20),
    ("butter", 32, 350, 4),
];
const UNSEEN_SUBSTANCES: &[SubstanceSpec] = &[
    ("wax", 60, 370, 20),
    ("orange juice", -2, 100, 4),
    ("milk", -1, 100, 4),
    ("gallium", 30, 2400, 20),
];
const SEEN_ANIMALS: &[&str] = &["ant", "beetle", "frog", "snail"];
const UNSEEN_ANIMALS: &[&str] = &["worm", "moth", "lizard", "bee"];
/// `(name, conductive)`.
const SEEN_THINGS: &[(&str, bool)] = &[
    ("rock", false),
    ("pencil", false),
    ("coin", true),
    ("sponge", false),
    ("book", false),
    ("key", true),
];
const UNSEEN_THINGS: &[(&str, bool)] = &[
    ("marble", false),
    ("stapler", true),
    ("shell", false),
    ("eraser", false),
    ("candle", false),
];
const SEEN_FOODS: &[&str] = &["apple", "potato", "banana", "lemon"];
const UNSEEN_FOODS: &[&str] = &["carrot", "onion", "pear"];
/// Objects the conductivity family tests (`L2` only), `(name, conductive)`.
const TEST_OBJECTS: &[(&str, bool)] = &[
    ("metal fork", true),
    ("wooden spoon", false),
    ("iron nail", true),
    ("plastic cup", false),
    ("copper wire", true),
    ("glass jar", false),
];
const SEEN_SEEDS: &[&str] = &["pea", "bean", "corn"];
const UNSEEN_SEEDS: &[&str] = &["sunflower", "tomato", "pumpkin"];
const SEEN_THRESHOLDS: &[i32] = &[30, 40, 50, 60];
const UNSEEN_THRESHOLDS: &[i32] = &[25, 45, 75];
const BOX_COLOURS: [Colour; 4] = [Colour::Red, Colour::Blue, Colour::Yellow, Colour::Purple];

/// The rooms every layout has, besides the hallway (room 0).
const CORE_ROOMS: [&str; 5] = ["kitchen", "workshop", "greenhouse", "art studio", "outside"];
/// Rooms seen layouts may add.
const SEEN_EXTRA_ROOMS: [&str; 2] = ["bathroom", "bedroom"];
/// Rooms unseen layouts add.
const UNSEEN_EXTRA_ROOMS: [&str; 5] = ["bathroom", "bedroom", "living room", "library", "foundry"];

/// The seen or the unseen pool of a kind of variant.
fn pick<T>(unseen: bool, seen: &'static [T], unseen_pool: &'static [T]) -> &'static [T] {
    if unseen { unseen_pool } else { seen }
}

/// The tier of a split name.
pub fn tier(split: &str) -> Tier {
    match split {
        "L1" => Tier::Unseen,
        "L2" => Tier::HeldOut,
        _ => Tier::Seen,
    }
}

fn split_salt(split: &str) -> u64 {
    split
        .bytes()
        .fold(0x6c61_6200_0000_0000u64, |h, b| splitmix(h ^ u64::from(b)))
}

/// A world under construction: rooms, furniture, then things placed in them.
struct Builder {
    rooms: Vec<&'static str>,
    parent: Vec<Option<usize>>,
    objects: Vec<Object>,
    substances: Vec<Substance>,
}

impl Builder {
    fn room(&self, name: &str) -> usize {
        self.rooms
            .iter()
            .position(|r| *r == name)
            .expect("layouts have every core room")
    }

    fn add(&mut self, name: impl Into<String>, kind: Kind, place: Place) -> usize {
        self.objects.push(Object::new(name, kind, place));
        self.objects.len() - 1
    }

    fn named(&self, name: &str) -> usize {
        self.objects
            .iter()
            .position(|o| o.name == name)
            .expect("furniture exists")
    }

    /// Containers an object may start in, in room `r` (and the room floor as `None`).
    fn spots(&self, r: usize) -> Vec<Place> {
        let mut s: Vec<Place> = (0..self.objects.len())
            .filter(|&o| {
                matches!(self.objects[o].kind, Kind::Surface | Kind::Cupboard)
                    && self.objects[o].place == Place::Room(r)
            })
            .map(Place::In)
            .collect();
        s.push(Place::Room(r));
        s
    }

    /// A random starting place in one of `rooms`.
    fn somewhere(&self, rng: &mut ChaCha8Rng, rooms: &[usize]) -> Place {
        let r = *rooms.choose(rng).expect("non-empty");
        *self.spots(r).choose(rng).expect("every room has a floor")
    }
}

/// The rooms and furniture of a layout. Seen layouts: the hallway, the five
/// core rooms and up to one extra, every room behind a door off the hallway.
/// Unseen layouts (L1): two or three extra rooms, the outside behind the
/// greenhouse and one extra room behind another.
fn layout(id: u64, unseen: bool) -> Builder {
    let mut rng = ChaCha8Rng::seed_from_u64(splitmix(0x6c61_625f_6c61_796f ^ splitmix(id)));
    let mut rooms: Vec<&'static str> = CORE_ROOMS.to_vec();
    let extra: Vec<&'static str> = if unseen {
        let n = rng.random_range(2..=3);
        UNSEEN_EXTRA_ROOMS
            .choose_multiple(&mut rng, n)
            .copied()
            .collect()
    } else {
        let n = rng.random_range(0..=1);
        SEEN_EXTRA_ROOMS
            .choose_multiple(&mut rng, n)
            .copied()
            .collect()
    };
    rooms.extend(&extra);
    rooms.shuffle(&mut rng);
    rooms.insert(0, "hallway");
    let mut parent = vec![Some(0); rooms.len()];
    parent[0] = None;
    let at = |name: &str| rooms.iter().position(|r| *r == name);
    if unseen {
        parent[at("outside").expect("core")] = at("greenhouse");
        if extra.len() >= 2 {
            parent[at(extra[1]).expect("added")] = at(extra[0]);
        }
    }
    let mut b = Builder {
        rooms,
        parent,
        objects: Vec::new(),
        substances: Vec::new(),
    };
    let furniture: &[(&str, &str, Kind)] = &[
        ("kitchen", "counter", Kind::Surface),
        ("kitchen", "cupboard", Kind::Cupboard),
        ("kitchen", "fridge", Kind::Cupboard),
        ("kitchen", "freezer", Kind::Appliance(Appliance::Freezer)),
        ("kitchen", "stove", Kind::Appliance(Appliance::Stove)),
        ("workshop", "workbench", Kind::Surface),
        ("workshop", "tool cabinet", Kind::Cupboard),
        (
            "workshop",
            "electrical circuit",
            Kind::Appliance(Appliance::Circuit),
        ),
        ("greenhouse", "potting table", Kind::Surface),
        ("greenhouse", "shelf", Kind::Surface),
        ("art studio", "table", Kind::Surface),
        ("art studio", "paint cabinet", Kind::Cupboard),
        ("bathroom", "bathroom cabinet", Kind::Cupboard),
        ("bedroom", "desk", Kind::Surface),
        ("bedroom", "closet", Kind::Cupboard),
        ("living room", "coffee table", Kind::Surface),
        ("library", "bookshelf", Kind::Surface),
        ("foundry", "metal bench", Kind::Surface),
    ];
    for &(room, name, kind) in furniture {
        if let Some(r) = b.rooms.iter().position(|x| *x == room) {
            // Layouts differ in which optional cupboards they have.
            if kind == Kind::Cupboard
                && !matches!(name, "fridge" | "paint cabinet")
                && rng.random_bool(0.3)
            {
                continue;
            }
            b.add(name, kind, Place::Room(r));
        }
    }
    b
}

/// Generates task `index` of split `split` (a name of
/// [`crate::env::Environment::splits`]). Deterministic; never fails.
pub fn generate(split: &'static str, index: u64) -> Task {
    let tier = tier(split);
    let mut rng = ChaCha8Rng::seed_from_u64(splitmix(split_salt(split) ^ splitmix(index)));
    let unseen = tier == Tier::Unseen;
    let mut b = match tier {
        Tier::Unseen => layout(1_000_000 + rng.random_range(0..1_000_000), true),
        _ => layout(rng.random_range(0..SEEN_LAYOUTS), false),
    };
    let family = match tier {
        Tier::HeldOut => *Family::HELD_OUT.choose(&mut rng).expect("non-empty"),
        _ => *Family::SEEN.choose(&mut rng).expect("non-empty"),
    };
    let all_rooms: Vec<usize> = (0..b.rooms.len()).collect();
    let (kitchen, workshop, greenhouse, outside) = (
        b.room("kitchen"),
        b.room("workshop"),
        b.room("greenhouse"),
        b.room("outside"),
    );
    // Seen layouts keep tools in their usual rooms; unseen ones anywhere.
    let tool_rooms = |usual: Vec<usize>| if unseen { all_rooms.clone() } else { usual };

    // Tools and vessels every world has.
    let p = b.somewhere(&mut rng, &tool_rooms(vec![kitchen, workshop]));
    let thermometer = b.add("thermometer", Kind::Thermometer, p);
    let p = b.somewhere(&mut rng, &tool_rooms(vec![greenhouse]));
    let can = b.add("watering can", Kind::WateringCan, p);
    let pot = b.add("flower pot", Kind::Pot, Place::In(b.named("potting table")));
    let p = b.somewhere(&mut rng, &tool_rooms(vec![greenhouse]));
    let soil = b.add("soil", Kind::Soil, p);
    let seed_pool = pick(unseen, SEEN_SEEDS, UNSEEN_SEEDS);
    let seed_names: Vec<&str> = seed_pool.choose_multiple(&mut rng, 2).copied().collect();
    let mut seeds = Vec::new();
    for s in &seed_names {
        let p = b.somewhere(&mut rng, &[greenhouse]);
        seeds.push(b.add(format!("{s} seed"), Kind::Seed, p));
    }
    let cabinet = b.named("paint cabinet");
    let paints: Vec<usize> = Colour::PRIMARY
        .iter()
        .map(|c| {
            b.add(
                format!("{} paint", c.name()),
                Kind::Paint(*c),
                Place::In(cabinet),
            )
        })
        .collect();
    let bowl = b.add("bowl", Kind::Bowl, Place::In(b.named("table")));

    // Answer boxes, two by two in random rooms (never the hallway in seen layouts).
    let box_rooms: Vec<usize> = if unseen {
        all_rooms.clone()
    } else {
        all_rooms[1..].to_vec()
    };
    let mut colours = BOX_COLOURS;
    colours.shuffle(&mut rng);
    let mut boxes = Vec::new();
    for pair in colours.chunks(2) {
        let r = *box_rooms.choose(&mut rng).expect("non-empty");
        for c in pair {
            boxes.push(b.add(
                format!("{} box", c.name()),
                Kind::AnswerBox(*c),
                Place::Room(r),
            ));
        }
    }

    // Living things outside (L1: outside or the greenhouse), things anywhere.
    let animal_rooms = if unseen {
        vec![outside, greenhouse]
    } else {
        vec![outside]
    };
    for a in pick(unseen, SEEN_ANIMALS, UNSEEN_ANIMALS).choose_multiple(&mut rng, 2) {
        let r = *animal_rooms.choose(&mut rng).expect("non-empty");
        let o = b.add(*a, Kind::Item, Place::Room(r));
        b.objects[o].alive = true;
    }
    let things = pick(unseen, SEEN_THINGS, UNSEEN_THINGS);
    let n_things = rng.random_range(3..=4);
    for &(t, conductive) in things.choose_multiple(&mut rng, n_things) {
        let p = b.somewhere(&mut rng, &all_rooms);
        let o = b.add(t, Kind::Item, p);
        b.objects[o].conductive = conductive;
    }

    // Substances in the kitchen: the task's (for a change of state) and distractors.
    let subs = pick(unseen, SEEN_SUBSTANCES, UNSEEN_SUBSTANCES);
    let chosen: Vec<SubstanceSpec> = subs.choose_multiple(&mut rng, 2).copied().collect();
    let mut substance_objects = Vec::new();
    for &(name, melt, boil, temp) in &chosen {
        b.substances.push(Substance { name, melt, boil });
        let kind = Kind::Substance((b.substances.len() - 1) as u8);
        let place = if temp < 0 {
            Place::In(b.named("freezer"))
        } else if temp < 10 {
            Place::In(b.named("fridge"))
        } else {
            *b.spots(kitchen).choose(&mut rng).expect("non-empty")
        };
        let o = b.add(name, kind, place);
        b.objects[o].temp = temp;
        substance_objects.push(o);
    }

    let stove = b.named("stove");
    let freezer = b.named("freezer");
    let circuit = b.named("electrical circuit");
    let mut goal = Goal {
        family,
        target: None,
        phase: Phase::Liquid,
        threshold: 0,
        boxes: [boxes[0], boxes[1]],
        colour: Colour::Green,
        ingredients: Vec::new(),
        vessel: None,
        device: None,
        tool: None,
        alive: true,
    };
    match family {
        Family::ChangeState => {
            let s = substance_objects[0];
            let sub = b.substances[0];
            let now = sub.phase(b.objects[s].temp);
            goal.phase = match now {
                Phase::Solid => Phase::Liquid,
                _ if sub.boil > super::world::STOVE_MAX => Phase::Solid,
                _ if rng.random_bool(0.5) => Phase::Gas,
                _ => Phase::Solid,
            };
            goal.target = Some(s);
            goal.device = Some(if goal.phase == Phase::Solid {
                freezer
            } else {
                stove
            });
        }
        Family::MeasureTemperature => {
            let food = *pick(unseen, SEEN_FOODS, UNSEEN_FOODS)
                .choose(&mut rng)
                .expect("non-empty");
            let th = *pick(unseen, SEEN_THRESHOLDS, UNSEEN_THRESHOLDS)
                .choose(&mut rng)
                .expect("non-empty");
            let p = b.somewhere(&mut rng, &all_rooms);
            let o = b.add(food, Kind::Item, p);
            let delta = rng.random_range(10..=50);
            b.objects[o].temp = if rng.random_bool(0.5) {
                th + delta
            } else {
                th - delta
            };
            goal.target = Some(o);
            goal.threshold = th;
            goal.tool = Some(thermometer);
        }
        Family::Conductivity => {
            let &(name, conductive) = TEST_OBJECTS.choose(&mut rng).expect("non-empty");
            let p = b.somewhere(&mut rng, &all_rooms);
            let o = b.add(name, Kind::Item, p);
            b.objects[o].conductive = conductive;
            goal.target = Some(o);
            goal.device = Some(circuit);
        }
        Family::PaintMixing => {
            let c = *Colour::SECONDARY.choose(&mut rng).expect("non-empty");
            let recipe = c.recipe().expect("secondary");
            goal.colour = c;
            goal.ingredients = recipe
                .iter()
                .map(|r| {
                    paints[Colour::PRIMARY
                        .iter()
                        .position(|p| p == r)
                        .expect("primary")]
                })
                .collect();
            goal.vessel = Some(bowl);
        }
        Family::GrowPlant => {
            goal.target = Some(seeds[0]);
            goal.ingredients = vec![soil, seeds[0]];
            goal.vessel = Some(pot);
            goal.tool = Some(can);
        }
        Family::FindLiving => {
            goal.alive = rng.random_bool(0.6);
        }
    }
    let here = rng.random_range(0..b.rooms.len());
    Task {
        split,
        index,
        world: World::new(b.rooms, b.parent, b.substances, b.objects, here),
        goal,
    }
}
