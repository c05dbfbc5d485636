//! How many previews render at once. A picture's buffers grow with its
//! pixels (a 4096 × 4096 one holds some ten bytes a pixel while it is drawn
//! and encoded), so renders are admitted a few at a time (one per core) and
//! within a budget of pixels across all of them; a preview that does not fit
//! now is refused with 503 and `Retry-After` rather than queued, so that
//! waiting requests hold no memory.

use std::sync::Arc;

use axum::http::StatusCode;
use tokio::sync::{OwnedSemaphorePermit, Semaphore};

use super::error::{ApiError, ApiResult};
use crate::render::{MAX_SIDE, Size};

/// Pixels rendered at once, across all previews: two of the largest.
pub(crate) const PIXEL_BUDGET: u32 = 2 * MAX_SIDE * MAX_SIDE;

/// The renders in progress and the pixels they hold.
pub(crate) struct PreviewSlots {
    renders: Arc<Semaphore>,
    pixels: Arc<Semaphore>,
}

/// A preview's place: held until its render has ended.
pub(crate) struct PreviewPermit {
    _render: OwnedSemaphorePermit,
    _pixels: OwnedSemaphorePermit,
}

impl PreviewSlots {
    /// At most `renders` at once, [`PIXEL_BUDGET`] pixels in all.
    pub(crate) fn new(renders: usize) -> PreviewSlots {
        PreviewSlots {
            renders: Arc::new(Semaphore::new(renders.max(1))),
            pixels: Arc::new(Semaphore::new(PIXEL_BUDGET as usize)),
        }
    }

    /// A place for a render of `size`, or 503 (`previews-busy`) with
    /// `Retry-After` if there is none now.
    pub(crate) fn try_admit(&self, size: Size) -> ApiResult<PreviewPermit> {
        let busy = || {
            ApiError::new(
                StatusCode::SERVICE_UNAVAILABLE,
                "previews-busy",
                "Previews busy",
                format!(
                    "the previews in progress use all the rendering the service allows at once; \
                     retry later, or ask for less than {size}"
                ),
            )
            .retry_after(2)
        };
        let render = self
            .renders
            .clone()
            .try_acquire_owned()
            .map_err(|_| busy())?;
        let pixels = self
            .pixels
            .clone()
            .try_acquire_many_owned(size.width * size.height)
            .map_err(|_| busy())?;
        Ok(PreviewPermit {
            _render: render,
            _pixels: pixels,
        })
    }
}
