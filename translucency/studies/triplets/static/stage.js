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

  // Size and show the decoded ``images`` inside ``stage``, or show ``tooSmall`` instead when the
  // window cannot hold them; ``form.dataset`` says the state ("too-small", then "shown") and the
  // scale. ``onPaint(frameTime)`` runs at the frame that paints them (performance.now's clock),
  // before the state reads "shown".
  function show(parts, onPaint) {
    var images = parts.images, form = parts.form;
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
      onPaint(frameTime);
      form.dataset.state = "shown";
    });
  }

  return {scale: scale, show: show};
})();
