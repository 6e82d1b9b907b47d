"""deckmark.bench"""
