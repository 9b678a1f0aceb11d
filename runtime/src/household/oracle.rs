//! A scripted oracle: a policy that plays from the agent's own knowledge (what
//! it has seen, not the hidden state) and solves every generated task within the
//! horizon. Its job is to prove that tasks are solvable; tests run it on every split.

use super::episode::Episode;
use super::world::{Action, Place};

/// The oracle's next action for `ep`, always one of the admissible actions.
pub fn act(ep: &Episode) -> Action {
    let w = &ep.world;
    let g = &ep.goal;
    let here = w.location;
    let goto_or_open = |r: usize| -> Action {
        if here != Some(r) {
            Action::GoTo(r)
        } else if !w.receptacles[r].open {
            Action::Open(r)
        } else {
            Action::Look
        }
    };
    if let Some(o) = w.held() {
        if w.objects[o].ty == g.object && !g.placed(w, o) {
            if let Some(p) = g.process()
                && !w.objects[o].has(p)
            {
                let r = (0..w.receptacles.len())
                    .find(|&r| w.receptacles[r].process() == Some(p))
                    .expect("every layout has every appliance");
                return if here == Some(r) {
                    Action::Apply(o, p)
                } else {
                    Action::GoTo(r)
                };
            }
            if let Some(k) = g.target {
                // Prefer a target that is already open; otherwise the first one.
                let targets: Vec<usize> = (0..w.receptacles.len())
                    .filter(|&r| w.receptacles[r].kind == k)
                    .collect();
                let r = targets
                    .iter()
                    .copied()
                    .find(|&r| w.receptacles[r].open)
                    .unwrap_or(targets[0]);
                return if here == Some(r) && w.receptacles[r].open {
                    Action::Put(o)
                } else {
                    goto_or_open(r)
                };
            }
        }
        // Holding something useless: put it down where we stand.
        if here.is_some_and(|r| w.receptacles[r].open) {
            return Action::Put(o);
        }
    }
    // Fetch a known goal object that still needs handling.
    let known = (0..w.objects.len()).find_map(|o| match w.objects[o].place {
        Place::In(r) if w.seen[o] && w.objects[o].ty == g.object && !g.placed(w, o) => Some((o, r)),
        _ => None,
    });
    if let Some((o, r)) = known {
        return if here == Some(r) && w.receptacles[r].open && w.held().is_none() {
            Action::Take(o)
        } else {
            goto_or_open(r)
        };
    }
    // Search: open where we stand if it is closed, else visit the next unseen place.
    if let Some(r) = here
        && !w.receptacles[r].open
    {
        return Action::Open(r);
    }
    match (0..w.receptacles.len()).find(|&r| !w.visited[r]) {
        Some(r) => Action::GoTo(r),
        None => Action::Look,
    }
}
