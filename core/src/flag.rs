//! A flag for plain-data scratch (see [`Flag`]).

/// A flag in plain data: 0 is false, anything else true (a `bool` is not valid for every byte,
/// so scratch holding one could not be seen in memory lent by another stage).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, bytemuck::Pod, bytemuck::Zeroable)]
#[repr(transparent)]
pub(crate) struct Flag(u8);

impl Flag {
    pub(crate) const NO: Self = Self(0);
    pub(crate) const YES: Self = Self(1);

    /// The flag for `b`.
    #[inline]
    pub(crate) const fn from(b: bool) -> Self {
        Self(b as u8)
    }

    /// Whether the flag is set.
    #[inline]
    pub(crate) const fn get(self) -> bool {
        self.0 != 0
    }
}
