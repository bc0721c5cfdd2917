//! GR-1's token layout (docs/DESIGN.md §3) and the attention mask over it.
//!
//! Per timestep: language (1), state (1), [scene (1)], for each camera its resampled patch
//! tokens then its CLS token, then the query tokens \[RTG\], \[ACTION\] and \[IMAGE\] × n per camera.
//! Attention is causal over the flattened sequence, and no token attends to a query token but
//! the query itself: queries read the past, nothing reads them, so inference can drop \[IMAGE\]
//! queries and nothing else changes.

/// What one token of a timestep is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Slot {
    Language,
    State,
    Scene,
    Patch { camera: usize, index: usize },
    Cls { camera: usize },
    RtgQuery,
    ActionQuery,
    ImageQuery { camera: usize, index: usize },
}

impl Slot {
    pub fn is_query(self) -> bool {
        matches!(
            self,
            Slot::RtgQuery | Slot::ActionQuery | Slot::ImageQuery { .. }
        )
    }
}

/// The tokens of one timestep, in order.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TokenLayout {
    pub slots: Vec<Slot>,
}

impl TokenLayout {
    pub fn gr1(
        cameras: usize,
        latents: usize,
        scene: bool,
        rtg_query: bool,
        image_queries: usize,
    ) -> Self {
        let mut slots = vec![Slot::Language, Slot::State];
        if scene {
            slots.push(Slot::Scene);
        }
        for camera in 0..cameras {
            slots.extend((0..latents).map(|index| Slot::Patch { camera, index }));
            slots.push(Slot::Cls { camera });
        }
        if rtg_query {
            slots.push(Slot::RtgQuery);
        }
        slots.push(Slot::ActionQuery);
        for camera in 0..cameras {
            slots.extend((0..image_queries).map(|index| Slot::ImageQuery { camera, index }));
        }
        Self { slots }
    }

    /// The layout inference uses: no \[IMAGE\] queries (nothing reads them).
    pub fn without_image_queries(&self) -> Self {
        Self {
            slots: self
                .slots
                .iter()
                .copied()
                .filter(|s| !matches!(s, Slot::ImageQuery { .. }))
                .collect(),
        }
    }

    pub fn tokens_per_step(&self) -> usize {
        self.slots.len()
    }

    pub fn position(&self, slot: Slot) -> Option<usize> {
        self.slots.iter().position(|s| *s == slot)
    }

    /// Input (non-query) slots, in order.
    /// Input tokens per step; they come first in every step ([`TokenLayout::gr1`]).
    pub fn inputs_per_step(&self) -> usize {
        self.slots.iter().filter(|s| !s.is_query()).count()
    }

    /// Query tokens per step; they follow the inputs.
    pub fn queries_per_step(&self) -> usize {
        self.slots.len() - self.inputs_per_step()
    }

    /// Whether every step lists its inputs before its queries (what the backbone's split
    /// attention relies on).
    pub fn queries_last(&self) -> bool {
        let p_in = self.inputs_per_step();
        self.slots
            .iter()
            .enumerate()
            .all(|(i, s)| s.is_query() == (i >= p_in))
    }

    /// Where `slot` sits among a step's query tokens (the backbone's output axis).
    pub fn query_position(&self, slot: Slot) -> Option<usize> {
        self.slots
            .iter()
            .filter(|s| s.is_query())
            .position(|s| *s == slot)
    }

    pub fn inputs(&self) -> Vec<usize> {
        (0..self.slots.len())
            .filter(|i| !self.slots[*i].is_query())
            .collect()
    }

    /// `blocked[q * n + k]`: may flat token `q` not attend to flat token `k`? For `steps`
    /// timesteps of this layout (n = steps × tokens_per_step).
    pub fn attention_blocked(&self, steps: usize) -> Vec<bool> {
        let p = self.slots.len();
        let n = steps * p;
        let mut blocked = vec![true; n * n];
        for q in 0..n {
            for k in 0..=q {
                let key_is_query = self.slots[k % p].is_query();
                if !key_is_query || k == q {
                    blocked[q * n + k] = false;
                }
            }
        }
        blocked
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_layout_follows_gr1_order() {
        let l = TokenLayout::gr1(2, 2, false, true, 1);
        use Slot::*;
        assert_eq!(
            l.slots,
            vec![
                Language,
                State,
                Patch {
                    camera: 0,
                    index: 0
                },
                Patch {
                    camera: 0,
                    index: 1
                },
                Cls { camera: 0 },
                Patch {
                    camera: 1,
                    index: 0
                },
                Patch {
                    camera: 1,
                    index: 1
                },
                Cls { camera: 1 },
                RtgQuery,
                ActionQuery,
                ImageQuery {
                    camera: 0,
                    index: 0
                },
                ImageQuery {
                    camera: 1,
                    index: 0
                },
            ]
        );
        assert_eq!(l.without_image_queries().tokens_per_step(), 10);
        assert!(
            !TokenLayout::gr1(1, 9, true, false, 0)
                .slots
                .contains(&RtgQuery)
        );
    }

    #[test]
    fn nothing_attends_to_a_query_and_nothing_sees_the_future() {
        let l = TokenLayout::gr1(1, 2, false, true, 1);
        let (p, steps) = (l.tokens_per_step(), 3);
        let n = p * steps;
        let b = l.attention_blocked(steps);
        for q in 0..n {
            for k in 0..n {
                let allowed = !b[q * n + k];
                if k > q {
                    assert!(!allowed, "{q} sees the future {k}");
                }
                if l.slots[k % p].is_query() && k != q {
                    assert!(!allowed, "{q} reads query {k}");
                }
                if k <= q && !l.slots[k % p].is_query() {
                    assert!(allowed, "{q} should see input {k}");
                }
            }
        }
    }
}
