//! Why an episode ended unsolved, read from what it did: the refusals of its last steps (an
//! object none of whose grasps the arm reaches, one it cannot lift clear, no way to put it
//! down), a reveal that stopped while actions went on, or the cap reached while it was still
//! revealing.

use crate::world::motion::Executed;
use crate::world::sim::Outcome;

/// Steps looked back over at the cap.
pub const WINDOW: usize = 10;

/// Why a run ended unsolved.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum Cause {
    /// An object the plan needed has no grasp the arm reaches without collision (pre-grasp or
    /// grasp pose, approach, or the path from home).
    NoGrasp,
    /// An object can be grasped but not lifted clear of what is round it.
    NoLift,
    /// Objects can be lifted but put down at none of the placements tried (or none exists).
    NoPlacement,
    /// Actions went on, none refused, and the unseen volume stopped shrinking.
    RevealStalled,
    /// The action cap came while the unseen volume was still shrinking.
    Cap,
}

/// Every cause, in the order the summary lists them.
pub const CAUSES: [Cause; 5] = [
    Cause::NoGrasp,
    Cause::NoLift,
    Cause::NoPlacement,
    Cause::RevealStalled,
    Cause::Cap,
];

impl Cause {
    /// How the summary names it.
    pub fn name(self) -> &'static str {
        match self {
            Cause::NoGrasp => "no reachable grasp",
            Cause::NoLift => "no collision-free lift",
            Cause::NoPlacement => "no placement",
            Cause::RevealStalled => "the reveal stalled",
            Cause::Cap => "the cap, still revealing",
        }
    }
}

/// The refusals of some planning rounds, summed: objects refused before the lift, at the
/// lift, and actions with no way to put the object down.
fn tally<'a>(rounds: impl Iterator<Item = &'a Executed>) -> (usize, usize, usize) {
    rounds.fold((0, 0, 0), |(g, l, p), e| {
        let [pre, grasp, approach, lift, home] = e.not_graspable;
        (
            g + pre + grasp + approach + home,
            l + lift,
            p + e.no_placement,
        )
    })
}

/// The refusal most often met, if any was.
fn by_refusals((grasp, lift, place): (usize, usize, usize)) -> Option<Cause> {
    if grasp + lift + place == 0 {
        None
    } else if lift >= grasp && lift >= place {
        Some(Cause::NoLift)
    } else if grasp >= place {
        Some(Cause::NoGrasp)
    } else {
        Some(Cause::NoPlacement)
    }
}

/// Why `out` ended unsolved (`None` if it was solved): when no action could be carried out,
/// the refusals of that last round (none at all: no placement anywhere); at the cap, the
/// cap itself if the unseen volume still shrank over the last [`WINDOW`] steps, else the
/// refusals met over them, else a stalled reveal.
pub fn cause_of(out: &Outcome) -> Option<Cause> {
    if out.solved {
        return None;
    }
    if let Some(last) = &out.refused {
        return Some(by_refusals(tally(std::iter::once(last))).unwrap_or(Cause::NoPlacement));
    }
    let steps = &out.steps;
    if steps.len() <= WINDOW {
        return Some(Cause::Cap);
    }
    let window = &steps[steps.len() - WINDOW..];
    let before = steps[steps.len() - WINDOW - 1].occluded_after;
    if window.last().map_or(before, |s| s.occluded_after) < before {
        return Some(Cause::Cap);
    }
    Some(
        by_refusals(tally(window.iter().filter_map(|s| s.motion.as_ref())))
            .unwrap_or(Cause::RevealStalled),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::world::sim::Step;
    use gpmp_core::geometry::math::Vec3;

    fn step(occluded_after: u32, refused: Option<[usize; 5]>) -> Step {
        Step {
            object: 0,
            name: String::new(),
            from: Vec3::zeros(),
            planned: Vec3::zeros(),
            to: Vec3::zeros(),
            reward: 0.0,
            revealed: 0,
            progress: 0.0,
            select_ms: 0.0,
            occluded_after,
            motion: refused.map(|not_graspable| Executed {
                not_graspable,
                ..Executed::default()
            }),
        }
    }

    fn ended(steps: Vec<Step>, refused: Option<Executed>) -> Outcome {
        Outcome {
            actions: steps.len(),
            solved: false,
            stopped: Some(String::new()),
            select_ms: Vec::new(),
            steps,
            collisions: 0,
            jaw_contacts: 0,
            safety: None,
            refused,
        }
    }

    #[test]
    fn a_last_round_of_refusals_names_its_most_frequent_one() {
        let lift = Executed {
            not_graspable: [1, 0, 0, 2, 0],
            ..Executed::default()
        };
        assert_eq!(cause_of(&ended(vec![], Some(lift))), Some(Cause::NoLift));
        let grasp = Executed {
            not_graspable: [1, 1, 0, 1, 0],
            no_placement: 1,
            ..Executed::default()
        };
        assert_eq!(cause_of(&ended(vec![], Some(grasp))), Some(Cause::NoGrasp));
        let nothing = Executed::default();
        assert_eq!(
            cause_of(&ended(vec![], Some(nothing))),
            Some(Cause::NoPlacement)
        );
        let mut solved = ended(vec![], None);
        solved.solved = true;
        assert_eq!(cause_of(&solved), None);
    }

    #[test]
    fn at_the_cap_a_shrinking_reveal_is_the_cap_and_a_flat_one_is_explained() {
        let shrinking: Vec<Step> = (0..30).map(|i| step(500 - i, None)).collect();
        assert_eq!(cause_of(&ended(shrinking, None)), Some(Cause::Cap));
        let flat_refused: Vec<Step> = (0..30)
            .map(|i| step(400, (i % 3 == 0).then_some([0, 1, 0, 0, 0])))
            .collect();
        assert_eq!(cause_of(&ended(flat_refused, None)), Some(Cause::NoGrasp));
        // Refusals before the window do not count.
        let early: Vec<Step> = (0..30)
            .map(|i| step(400, (i < 5).then_some([0, 0, 0, 3, 0])))
            .collect();
        assert_eq!(cause_of(&ended(early, None)), Some(Cause::RevealStalled));
    }
}
