//! Files in and out: the toolkit's image files ([`image`]: float32 TIFF fields, 8/16-bit
//! PNG and TIFF colour images) and the output folders a run owns ([`outdir`]: files
//! that appear whole or not at all, stale outputs removed, the folder's owner marked) and
//! the tone encoding an image declares ([`tone`]).

pub mod image;
pub mod outdir;
pub mod tone;
