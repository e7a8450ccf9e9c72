//! Heap accounting (issue 7: memory per particle): the bytes each long-lived
//! buffer holds, by capacity, so a change can be checked buffer by buffer.

/// Heap bytes a `Vec` holds (its capacity, not its length).
#[inline]
pub fn vec_bytes<T>(v: &Vec<T>) -> usize {
    v.capacity() * std::mem::size_of::<T>()
}

/// Heap bytes of a `Vec` and of what each of its elements holds (`each`).
pub fn vec_bytes_with<T>(v: &Vec<T>, each: impl Fn(&T) -> usize) -> usize {
    vec_bytes(v) + v.iter().map(each).sum::<usize>()
}
