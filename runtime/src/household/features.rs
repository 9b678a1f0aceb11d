//! Features the policy reads: one row per admissible action, made of the
//! state's features followed by the action's.
//!
//! Every feature is *relative to the goal* ("this object is of the goal type",
//! "this receptacle is where the goal's process happens") rather than an
//! identity ("this is apple 2"), so a policy can act on object instances,
//! layouts and — as far as the goal's parts are shared — task types it never saw.
//! Process verbs (clean, heat, cool, examine) share one verb feature plus a
//! "this is the goal's process" flag, the way a language model would know that
//! "cool" goes with "fridge".

use super::episode::Episode;
use super::world::{Action, Place};

/// Number of state features.
pub const STATE_FEATURES: usize = 16;
/// Number of action features.
pub const ACTION_FEATURES: usize = 18;
/// Width of one row (state then action features).
pub const FEATURES: usize = STATE_FEATURES + ACTION_FEATURES;

fn b(x: bool) -> f32 {
    f32::from(u8::from(x))
}

/// Appends one row of [`FEATURES`] values per action in `actions` to `out`.
pub fn encode(ep: &Episode, actions: &[Action], out: &mut Vec<f32>) {
    let w = &ep.world;
    let g = &ep.goal;
    let n_obj = w.objects.len();
    let held = w.held();
    let goal_obj = |o: usize| w.objects[o].ty == g.object;
    let placed = |o: usize| g.placed(w, o);
    // Receptacles known to hold a goal object that still needs handling.
    let wanted_at = |r: usize| {
        (0..n_obj)
            .any(|o| w.seen[o] && goal_obj(o) && !placed(o) && w.objects[o].place == Place::In(r))
    };
    let need = g.task.place_count();
    let placed_n = g.placed_count(w);
    let here = w.location;
    let at_process =
        here.is_some_and(|r| w.receptacles[r].process() == g.process() && g.process().is_some());
    let at_target = here.is_some_and(|r| Some(w.receptacles[r].kind) == g.target);
    let n_rec = w.receptacles.len();
    let visited = w.visited.iter().filter(|v| **v).count();

    let mut state = [0f32; STATE_FEATURES];
    state[0] = 1.0;
    state[1] = b(held.is_some());
    state[2] = b(held.is_some_and(goal_obj));
    state[3] = b(held.is_some_and(|o| g.ready(w, o)));
    state[4] = b(held.is_some_and(|o| !goal_obj(o)));
    state[5] = b(g.process().is_some());
    state[6] = b(need > 0);
    state[7] = b(need > 1);
    state[8] = if need > 0 {
        placed_n as f32 / need as f32
    } else {
        0.0
    };
    state[9] = b((0..n_obj).any(|o| w.seen[o] && goal_obj(o) && !placed(o) && held != Some(o)));
    state[10] = b(here.is_some_and(wanted_at));
    state[11] = ep.steps() as f32 / ep.horizon() as f32;
    state[12] = visited as f32 / n_rec as f32;
    state[13] = b(at_process);
    state[14] = b(at_target);
    state[15] = b(here.is_some_and(|r| !w.receptacles[r].open));

    for &a in actions {
        out.extend_from_slice(&state);
        let mut f = [0f32; ACTION_FEATURES];
        let rec_feats = |f: &mut [f32; ACTION_FEATURES], r: usize| {
            let rec = &w.receptacles[r];
            f[11] = b(Some(rec.kind) == g.target);
            f[12] = b(g.process().is_some() && rec.process() == g.process());
            f[13] = b(w.visited[r]);
            f[14] = b(wanted_at(r));
            f[15] = b(!rec.open);
        };
        let obj_feats = |f: &mut [f32; ACTION_FEATURES], o: usize| {
            f[8] = b(goal_obj(o));
            f[9] = b(g.ready(w, o));
            f[10] = b(placed(o));
        };
        match a {
            Action::GoTo(r) => {
                f[0] = 1.0;
                rec_feats(&mut f, r);
            }
            Action::Open(r) => {
                f[1] = 1.0;
                rec_feats(&mut f, r);
            }
            Action::Close(r) => {
                f[2] = 1.0;
                rec_feats(&mut f, r);
            }
            Action::Take(o) => {
                f[3] = 1.0;
                obj_feats(&mut f, o);
                if let Some(r) = here {
                    rec_feats(&mut f, r);
                }
            }
            Action::Put(o) => {
                f[4] = 1.0;
                obj_feats(&mut f, o);
                if let Some(r) = here {
                    rec_feats(&mut f, r);
                }
            }
            Action::Apply(o, p) => {
                f[5] = 1.0;
                obj_feats(&mut f, o);
                f[16] = b(g.process() == Some(p));
                f[17] = b(!w.objects[o].has(p));
            }
            Action::Look => f[6] = 1.0,
            Action::Inventory => f[7] = 1.0,
        }
        out.extend_from_slice(&f);
    }
}
