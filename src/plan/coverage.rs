//! Which of a plan's points a directory holds: all of them for a whole scan, one shard's
//! contiguous run for a `--partial` view of a shard. Readers index by point and leave the
//! others out; every output of a partial view carries [`Coverage::label`].

use std::ops::Range;

/// The points a view of a scan holds, of `total`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Coverage {
    pub points: Range<u64>,
    pub total: u64,
}

impl Coverage {
    pub fn whole(total: u64) -> Coverage {
        Coverage {
            points: 0..total,
            total,
        }
    }

    pub fn is_whole(&self) -> bool {
        self.points == (0..self.total)
    }

    pub fn holds(&self, point: u64) -> bool {
        self.points.contains(&point)
    }

    /// `partial: 72 of 144 points (points 72-143)` (the `point` column's numbers), or `None`
    /// for a whole view.
    pub fn label(&self) -> Option<String> {
        (!self.is_whole()).then(|| {
            format!(
                "partial: {} of {} points (points {}-{})",
                self.points.end - self.points.start,
                self.total,
                self.points.start,
                self.points.end.saturating_sub(1)
            )
        })
    }
}

#[cfg(test)]
mod tests {
    use super::Coverage;

    #[test]
    fn label_says_how_much_of_the_plan() {
        assert_eq!(Coverage::whole(144).label(), None);
        let c = Coverage {
            points: 72..144,
            total: 144,
        };
        assert_eq!(
            c.label().as_deref(),
            Some("partial: 72 of 144 points (points 72-143)")
        );
        assert!(c.holds(72) && !c.holds(71) && !c.holds(144));
    }
}
