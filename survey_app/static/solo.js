// A per-strategy questionnaire page: play the robot filmed alone, report play and ended as the trial
// page does, and unlock the questions once the server believed the clip was watched to its end
// (it counts the bytes it sent and times play to ended on its own clock; the page only reports).
// A 409 with wait_s asks again after that long; one with retry asks to watch the clip again.
"use strict";
(function () {
  const root = document.getElementById("rated");
  const video = document.getElementById("clip");
  const playButton = document.getElementById("play");
  const items = document.getElementById("items");
  const status = document.getElementById("watch-status");
  const nextClip = document.getElementById("next-clip");
  const csrf = document.querySelector('meta[name="csrf-token"]').content;
  const clipId = root.dataset.clipId;
  const sleep = (ms) => new Promise((resolve) => setTimeout(resolve, ms));

  async function report(kind, mediaTime) {
    for (let attempt = 0; attempt < 20; attempt++) {
      try {
        const response = await fetch(root.dataset.eventUrl, {
          method: "POST",
          headers: {"Content-Type": "application/json", "X-CSRFToken": csrf},
          credentials: "same-origin",
          body: JSON.stringify({clip_id: clipId, kind: kind, media_time_s: mediaTime}),
        });
        if (response.status < 500) return response;
      } catch (err) { /* a network failure: ask again */ }
      await sleep(Math.min(250 * 2 ** attempt, 5000));
    }
    return null;
  }

  async function ended() {
    for (;;) {
      const response = await report("ended", video.duration || null);
      if (response && response.ok) {
        items.disabled = false;
        status.textContent = "Thank you. Please rate the robot below; you may replay the video.";
        if (nextClip && window.preloadClip) window.preloadClip(nextClip);
        return;
      }
      const body = response ? await response.json().catch(() => ({})) : {};
      if (body.wait_s > 0) {
        await sleep(body.wait_s * 1000);
        continue;
      }
      status.textContent = (body.error || "The video could not be checked.") + " Please watch it again, at normal speed.";
      playButton.disabled = false;
      return;
    }
  }

  playButton.addEventListener("click", () => {
    playButton.disabled = true;
    video.playbackRate = 1;
    video.currentTime = 0;
    video.play().catch(() => { playButton.disabled = false; });
    report("play", 0);
  });
  video.addEventListener("ratechange", () => { if (video.playbackRate !== 1) video.playbackRate = 1; });
  video.addEventListener("ended", () => { playButton.disabled = false; playButton.textContent = "Replay"; ended(); });
})();
