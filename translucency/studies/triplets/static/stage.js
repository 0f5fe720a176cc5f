// How a 2AFC trial shows its three images, shared by the runner's trial page (trial.js) and the
// jsPsych experiment (experiment.js), so that both follow one display rule: the images are sized
// with a whole number k of device pixels per image pixel (never smoothed), the largest k at which
// the reference above the two candidates fits the window (at most 320 CSS px an image; "native"
// display keeps k = 1), and shown together; the response-time clock starts at the frame that
// paints them.
window.TranslucencyStage = (function () {
  "use strict";

  // The largest such k for images of w x h pixels; 0: not even k = 1 fits.
  function scale(w, h, native) {
    var dpr = window.devicePixelRatio || 1;
    var spareW = window.innerWidth - 100;           // page padding, gap and candidate borders
    var spareH = window.innerHeight - 190;          // progress bar, captions, hint
    var fitsAt = function (k) { return 2 * k * w / dpr <= spareW && 2 * k * h / dpr <= spareH; };
    if (!fitsAt(1)) { return 0; }
    if (native) { return 1; }
    var k = 1;
    while (fitsAt(k + 1) && (k + 1) * w / dpr <= 320) { k += 1; }
    return k;
  }

  // Show a trial's ``parts.images`` inside ``parts.stage`` once all have decoded (else
  // ``parts.loadError``), sized at scale(), or ``parts.tooSmall`` instead while the window cannot
  // hold them; again at every resize after that. ``parts.form.dataset`` says the state
  // ("too-small", "load-error", then "shown", set at the frame that paints the images) and the
  // scale. Returns {shownAt(): that frame's time (performance.now's clock; null before), stop():
  // no more resizing}.
  function start(parts) {
    var images = parts.images, form = parts.form;
    var shownAt = null;
    function show() {
      var k = scale(images[0].naturalWidth, images[0].naturalHeight, parts.native);
      if (k === 0) {
        parts.stage.hidden = true;
        parts.tooSmall.hidden = false;
        form.dataset.state = "too-small";
        return;
      }
      parts.stage.hidden = false;
      parts.tooSmall.hidden = true;
      var dpr = window.devicePixelRatio || 1;
      images.forEach(function (img) {
        img.style.width = (k * img.naturalWidth / dpr) + "px";
        img.style.height = (k * img.naturalHeight / dpr) + "px";
      });
      form.dataset.scale = String(k);
      parts.stage.style.visibility = "visible";
      requestAnimationFrame(function (frameTime) {
        if (shownAt === null) { shownAt = frameTime; }
        form.dataset.state = "shown";
      });
    }
    function onResize() { if (shownAt !== null || form.dataset.state === "too-small") { show(); } }
    window.addEventListener("resize", onResize);
    Promise.all(images.map(function (img) { return img.decode(); })).then(show, function () {
      parts.loadError.hidden = false;
      form.dataset.state = "load-error";
    });
    return {
      shownAt: function () { return shownAt; },
      stop: function () { window.removeEventListener("resize", onResize); },
    };
  }

  // The answer a key press gives: F or the left arrow "a", J or the right arrow "b", else null
  // (a held key's repeats too).
  function keyChoice(ev) {
    if (ev.repeat) { return null; }
    var key = ev.key;
    if (key === "f" || key === "F" || key === "ArrowLeft") { return "a"; }
    if (key === "j" || key === "J" || key === "ArrowRight") { return "b"; }
    return null;
  }

  return {scale: scale, start: start, keyChoice: keyChoice};
})();
